# drum_server_metrics: the daemon's Prometheus counters and the /metrics server
# (metrics.h). Uses only base.
add_library(drum_server_metrics STATIC metrics.cc)
target_link_libraries(drum_server_metrics PUBLIC drum_base PRIVATE PkgConfig::HTTPLIB Threads::Threads)
drum_warnings(drum_server_metrics)
