# Client tests (issue 7), included from tests/CMakeLists.txt. The Python
# client, its command line and the curl scripts run against the real
# qmap-server binary, which each test starts on an ephemeral port with a
# temporary data dir. Debian's python3 (unittest; no pytest needed).
# Without the qmap-server target the server tests print a reason and count
# as skipped.
set(_qmap_clients_dir ${CMAKE_CURRENT_LIST_DIR})
if(TARGET qmap-server)
  set(_qmap_server_env "QMAP_SERVER=$<TARGET_FILE:qmap-server>")
  set(_qmap_server_file "$<TARGET_FILE:qmap-server>")
else()
  set(_qmap_server_env "QMAP_SERVER=none")
  set(_qmap_server_file "")
endif()
set(_qmap_client_env ${_qmap_server_env}
    "QMAP_TEST_DATA_DIR=${_qmap_clients_dir}/../tests/data"
    "PYTHONDONTWRITEBYTECODE=1" "QMAP_URL=" "QMAP_API_KEY=")

foreach(_t retry api cli curl)
  add_test(NAME clients_python_${_t}
           COMMAND /usr/bin/python3 -m unittest -v tests.test_${_t}
           WORKING_DIRECTORY ${_qmap_clients_dir}/python)
  set_tests_properties(clients_python_${_t} PROPERTIES
    LABELS fast TIMEOUT 180
    ENVIRONMENT "${_qmap_client_env}"
    SKIP_REGULAR_EXPRESSION "QMAP_CLIENT_TESTS_SKIPPED")
endforeach()

add_test(NAME docker_check_dockerfile
         COMMAND /bin/sh ${_qmap_clients_dir}/../docker/check_dockerfile.sh ${_qmap_server_file})
set_tests_properties(docker_check_dockerfile PROPERTIES LABELS fast TIMEOUT 60)

# The check must catch a fault: the Dockerfile without its USER line.
file(READ ${_qmap_clients_dir}/../docker/Dockerfile _qmap_dockerfile)
string(REGEX REPLACE "\nUSER [^\n]*" "" _qmap_dockerfile "${_qmap_dockerfile}")
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/Dockerfile.no-user "${_qmap_dockerfile}")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_qmap_clients_dir}/../docker/Dockerfile)
add_test(NAME docker_check_dockerfile_catches_root
         COMMAND /bin/sh ${_qmap_clients_dir}/../docker/check_dockerfile.sh)
set_tests_properties(docker_check_dockerfile_catches_root PROPERTIES LABELS fast TIMEOUT 60
  ENVIRONMENT "QMAP_DOCKERFILE=${CMAKE_CURRENT_BINARY_DIR}/Dockerfile.no-user"
  PASS_REGULAR_EXPRESSION "FAIL: runtime stage has no USER")
