include(GoogleTest)
find_package(GTest REQUIRED)
# Each suite lives in its own folder and registers its own binary.
foreach(suite base engine analysis storage convert server client browser)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${suite}/CMakeLists.txt)
    add_subdirectory(${suite})
  endif()
endforeach()


# Every include goes the way the rooms allow (ARCHITECTURE.md "Rooms", ci/check-rooms.sh).
add_test(NAME RoomsIncludeOnlyWhatTheyMayUse
         COMMAND sh ${CMAKE_SOURCE_DIR}/ci/check-rooms.sh ${CMAKE_SOURCE_DIR})
# No function outside a kernel runs past 80 lines without a stated reason
# (ci/check-function-length.py); its self-test plants long functions and sees it fail.
add_test(NAME FunctionsStayShort
         COMMAND python3 ${CMAKE_SOURCE_DIR}/ci/check-function-length.py ${CMAKE_SOURCE_DIR})
add_test(NAME FunctionLengthCheckerSelfTest
         COMMAND python3 ${CMAKE_SOURCE_DIR}/ci/check-function-length.py --self-test)
