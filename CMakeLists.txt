cmake_minimum_required(VERSION 3.20)
project(qmap VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(QMAP_WERROR "Build with -Wall -Wextra -Werror (CI turns this on)" OFF)
option(QMAP_BUILD_TESTS "Build the Catch2 tests and the benchmark" ON)

add_compile_options(-Wall -Wextra)
if(QMAP_WERROR)
  add_compile_options(-Werror)
endif()

find_package(Threads REQUIRED)
find_package(draco CONFIG REQUIRED)
find_package(embree 3.13 CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(OpenMesh CONFIG REQUIRED)
find_package(SQLite3 REQUIRED)

add_subdirectory(core)
add_subdirectory(server)

if(QMAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
