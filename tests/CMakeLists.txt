include(GoogleTest)
find_package(GTest REQUIRED)
# Each suite lives in its own folder and registers its own binary.
foreach(suite engine analysis storage convert server client browser)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${suite}/CMakeLists.txt)
    add_subdirectory(${suite})
  endif()
endforeach()


# Every include goes the way the rooms allow (ARCHITECTURE.md "Rooms", ci/check-rooms.sh).
add_test(NAME RoomsIncludeOnlyWhatTheyMayUse
         COMMAND sh ${CMAKE_SOURCE_DIR}/ci/check-rooms.sh ${CMAKE_SOURCE_DIR})
