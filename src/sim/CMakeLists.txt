# The tabletop MJCF is compiled into the library as a string, so fpc runs from anywhere.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/tabletop.xml FPC_TABLETOP_XML)
configure_file(tabletop_xml.h.in ${CMAKE_CURRENT_BINARY_DIR}/sim/tabletop_xml.h @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS tabletop.xml)

add_library(fpc_sim world.cc renderer.cc tasks.cc taxonomy.cc expert.cc perturbation.cc episode.cc recorder.cc video.cc failures.cc oracle.cc)
target_include_directories(fpc_sim PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(fpc_sim PUBLIC fpc_core fpc_data fpc_supervisor mujoco::mujoco PRIVATE ${CMAKE_DL_LIBS})

# MP4 writing (libav), loaded by video.cc on first use.
add_library(fpc_video MODULE video_module.cc)
target_include_directories(fpc_video PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(fpc_video PRIVATE PkgConfig::LIBAV mujoco::mujoco)
set_target_properties(fpc_video PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR} CXX_VISIBILITY_PRESET hidden)
add_dependencies(fpc_sim fpc_video)
