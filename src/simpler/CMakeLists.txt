# The Vulkan layer SIMPLER's processes render through (features_layer.cc says why): built where
# Vulkan's headers are (scripts/setup.sh --simpler installs libvulkan-dev), into BUILD/vulkan/
# beside its manifest, the folder python -m fpc.simpler points VK_LAYER_PATH at. It links no
# Vulkan library (the loader calls it) and is built without sanitizers, since it is loaded into a
# python that is not instrumented.
find_path(FPC_VULKAN_LAYER_H vulkan/vk_layer.h)
if(NOT FPC_VULKAN_LAYER_H OR SKBUILD)
  return()
endif()
add_library(VkLayer_fpc_simpler_features MODULE features_layer.cc)
target_include_directories(VkLayer_fpc_simpler_features SYSTEM PRIVATE ${FPC_VULKAN_LAYER_H})
target_compile_options(VkLayer_fpc_simpler_features PRIVATE -fvisibility=hidden -fno-sanitize=all)
target_link_options(VkLayer_fpc_simpler_features PRIVATE -fno-sanitize=all)
set_target_properties(VkLayer_fpc_simpler_features PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/vulkan)
configure_file(VkLayer_fpc_simpler_features.json.in ${CMAKE_BINARY_DIR}/vulkan/VkLayer_fpc_simpler_features.json
               COPYONLY)
