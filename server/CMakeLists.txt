# The application layer: JSON views of core results (shared by the CLI and,
# later, the HTTP server) and the executables.
add_library(qmap_app STATIC src/report_json.cpp src/job_store.cpp)
target_include_directories(qmap_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(qmap_app PUBLIC qmap_core nlohmann_json::nlohmann_json
                               PRIVATE SQLite::SQLite3)

add_executable(qmap cli/qmap_main.cpp)
target_link_libraries(qmap PRIVATE qmap_app)
