# The application layer: JSON views of core results (shared by the CLI and
# the HTTP server) and the executables.
add_library(qmap_app STATIC src/report_json.cpp src/job_store.cpp)
target_include_directories(qmap_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(qmap_app PUBLIC qmap_core nlohmann_json::nlohmann_json
                               PRIVATE SQLite::SQLite3)

add_executable(qmap cli/qmap_main.cpp)
target_link_libraries(qmap PRIVATE qmap_app)

# The service (issue 6): configuration, worker pool and HTTP API in a library,
# a small main. Debian's cpp-httplib has no CMake config; its .pc carries the
# defines its compiled .so was built with (leaving them out changes the class
# layout), so link PkgConfig::HTTPLIB, never a bare -lcpp-httplib.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
add_library(qmap_http STATIC src/http/server_config.cpp src/http/job_runner.cpp
                             src/http/http_api.cpp)
target_link_libraries(qmap_http PUBLIC qmap_app PRIVATE PkgConfig::HTTPLIB Threads::Threads)

add_executable(qmap-server cli/qmap_server.cpp)
target_link_libraries(qmap-server PRIVATE qmap_http Threads::Threads)
