# The core library: geometry and I/O, no HTTP and no JSON.
file(GLOB_RECURSE QMAP_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(qmap_core STATIC ${QMAP_CORE_SOURCES})
target_include_directories(qmap_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                     PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
# Draco, Embree and OpenMesh are private: only io/draco.cpp,
# raycast/embree_scene.cpp and sliver_collapse.cpp see them.
target_link_libraries(qmap_core PUBLIC Threads::Threads PRIVATE draco::draco embree OpenMeshCore)
# Debian's draco config exports its include dir without the draco/ prefix expected
# by its own headers' "draco/..." includes; /usr/include covers both.
