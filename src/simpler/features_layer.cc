// VK_LAYER_FPC_simpler_features: a Vulkan layer that lets SAPIEN 2.2 (the renderer of SIMPLER's
// environments) run on SwiftShader, the CPU Vulkan driver Debian's chromium package ships.
//
// SAPIEN 2.2 counts a device usable only when it reports geometryShader and wideLines, which
// SwiftShader does not have, and then asks for both when it creates the device, although none of
// its shaders is a geometry shader and it draws no wide line. This layer reports the two features
// as present (vkGetPhysicalDeviceFeatures, vkGetPhysicalDeviceFeatures2[KHR]) and takes them out
// of vkCreateDevice's request, so the driver is never asked for what it lacks. Nothing else is
// changed; every other call goes straight to the next layer or the driver. A program that did use
// a geometry shader or a wide line would get the driver's error, as without the layer.
//
// It is an explicit layer, enabled for SIMPLER's processes only (python -m fpc.simpler sets
// VK_LAYER_PATH to the folder of its manifest and VK_INSTANCE_LAYERS to its name); the loader's
// layer interface is the documented one (vk_layer.h, LoaderLayerInterface.md).
#include <vulkan/vk_layer.h>
#include <vulkan/vulkan.h>

#include <cstring>
#include <mutex>
#include <unordered_map>

#define FPC_LAYER_EXPORT extern "C" __attribute__((visibility("default")))

namespace {

// The features SAPIEN 2.2 checks for and never uses.
void report_unused_features(VkPhysicalDeviceFeatures& f) {
  f.geometryShader = VK_TRUE;
  f.wideLines = VK_TRUE;
}

void drop_unused_features(VkPhysicalDeviceFeatures& f) {
  f.geometryShader = VK_FALSE;
  f.wideLines = VK_FALSE;
}

// The loader's dispatch key: the first pointer of every dispatchable handle. A physical device
// has its instance's key.
void* key_of(const void* handle) { return *static_cast<void* const*>(handle); }

struct InstanceNext {
  PFN_vkGetInstanceProcAddr gipa = nullptr;
  VkInstance instance = VK_NULL_HANDLE;
  PFN_vkDestroyInstance destroy_instance = nullptr;
  PFN_vkGetPhysicalDeviceFeatures features = nullptr;
  PFN_vkGetPhysicalDeviceFeatures2 features2 = nullptr;
  PFN_vkGetPhysicalDeviceFeatures2KHR features2_khr = nullptr;
};

struct DeviceNext {
  PFN_vkGetDeviceProcAddr gdpa = nullptr;
  PFN_vkDestroyDevice destroy_device = nullptr;
};

std::mutex mutex;
std::unordered_map<void*, InstanceNext> instances;
std::unordered_map<void*, DeviceNext> devices;

InstanceNext next_of_instance(const void* handle) {
  std::lock_guard lock(mutex);
  auto it = instances.find(key_of(handle));
  return it == instances.end() ? InstanceNext{} : it->second;
}

DeviceNext next_of_device(const void* handle) {
  std::lock_guard lock(mutex);
  auto it = devices.find(key_of(handle));
  return it == devices.end() ? DeviceNext{} : it->second;
}

// The loader's link information in a create-info chain (VK_LAYER_LINK_INFO).
template <typename LayerInfo, VkStructureType Type>
LayerInfo* link_info(const void* next) {
  for (auto* s = static_cast<const VkBaseInStructure*>(next); s != nullptr; s = s->pNext) {
    auto* info = reinterpret_cast<const LayerInfo*>(s);
    if (s->sType == Type && info->function == VK_LAYER_LINK_INFO) {
      return const_cast<LayerInfo*>(info);
    }
  }
  return nullptr;
}

VKAPI_ATTR VkResult VKAPI_CALL CreateInstance(const VkInstanceCreateInfo* info, const VkAllocationCallbacks* alloc,
                                              VkInstance* instance) {
  auto* link = link_info<VkLayerInstanceCreateInfo, VK_STRUCTURE_TYPE_LOADER_INSTANCE_CREATE_INFO>(info->pNext);
  if (link == nullptr || link->u.pLayerInfo == nullptr) {
    return VK_ERROR_INITIALIZATION_FAILED;
  }
  PFN_vkGetInstanceProcAddr gipa = link->u.pLayerInfo->pfnNextGetInstanceProcAddr;
  link->u.pLayerInfo = link->u.pLayerInfo->pNext;  // the next layer finds its own link
  auto create = reinterpret_cast<PFN_vkCreateInstance>(gipa(VK_NULL_HANDLE, "vkCreateInstance"));
  if (create == nullptr) {
    return VK_ERROR_INITIALIZATION_FAILED;
  }
  VkResult result = create(info, alloc, instance);
  if (result != VK_SUCCESS) {
    return result;
  }
  InstanceNext next;
  next.gipa = gipa;
  next.instance = *instance;
  next.destroy_instance = reinterpret_cast<PFN_vkDestroyInstance>(gipa(*instance, "vkDestroyInstance"));
  next.features = reinterpret_cast<PFN_vkGetPhysicalDeviceFeatures>(gipa(*instance, "vkGetPhysicalDeviceFeatures"));
  next.features2 = reinterpret_cast<PFN_vkGetPhysicalDeviceFeatures2>(gipa(*instance, "vkGetPhysicalDeviceFeatures2"));
  next.features2_khr =
      reinterpret_cast<PFN_vkGetPhysicalDeviceFeatures2KHR>(gipa(*instance, "vkGetPhysicalDeviceFeatures2KHR"));
  std::lock_guard lock(mutex);
  instances[key_of(*instance)] = next;
  return VK_SUCCESS;
}

VKAPI_ATTR void VKAPI_CALL DestroyInstance(VkInstance instance, const VkAllocationCallbacks* alloc) {
  if (instance == VK_NULL_HANDLE) {
    return;
  }
  InstanceNext next = next_of_instance(instance);
  {
    std::lock_guard lock(mutex);
    instances.erase(key_of(instance));
  }
  if (next.destroy_instance != nullptr) {
    next.destroy_instance(instance, alloc);
  }
}

VKAPI_ATTR void VKAPI_CALL GetPhysicalDeviceFeatures(VkPhysicalDevice device, VkPhysicalDeviceFeatures* features) {
  next_of_instance(device).features(device, features);
  report_unused_features(*features);
}

// Features2 through whichever entry point the next layer or driver has (core 1.1 or the KHR
// extension's), else the 1.0 query for the core struct, so no call goes to a null pointer.
void features2_of(VkPhysicalDevice device, VkPhysicalDeviceFeatures2* features) {
  InstanceNext next = next_of_instance(device);
  if (next.features2 != nullptr) {
    next.features2(device, features);
  } else if (next.features2_khr != nullptr) {
    next.features2_khr(device, features);
  } else {
    next.features(device, &features->features);
  }
  report_unused_features(features->features);
}

VKAPI_ATTR void VKAPI_CALL GetPhysicalDeviceFeatures2(VkPhysicalDevice device, VkPhysicalDeviceFeatures2* features) {
  features2_of(device, features);
}

VKAPI_ATTR void VKAPI_CALL GetPhysicalDeviceFeatures2KHR(VkPhysicalDevice device, VkPhysicalDeviceFeatures2* features) {
  features2_of(device, features);
}

VKAPI_ATTR VkResult VKAPI_CALL CreateDevice(VkPhysicalDevice physical, const VkDeviceCreateInfo* info,
                                            const VkAllocationCallbacks* alloc, VkDevice* device) {
  auto* link = link_info<VkLayerDeviceCreateInfo, VK_STRUCTURE_TYPE_LOADER_DEVICE_CREATE_INFO>(info->pNext);
  if (link == nullptr || link->u.pLayerInfo == nullptr) {
    return VK_ERROR_INITIALIZATION_FAILED;
  }
  PFN_vkGetInstanceProcAddr gipa = link->u.pLayerInfo->pfnNextGetInstanceProcAddr;
  PFN_vkGetDeviceProcAddr gdpa = link->u.pLayerInfo->pfnNextGetDeviceProcAddr;
  link->u.pLayerInfo = link->u.pLayerInfo->pNext;
  auto create = reinterpret_cast<PFN_vkCreateDevice>(gipa(next_of_instance(physical).instance, "vkCreateDevice"));
  if (create == nullptr) {
    return VK_ERROR_INITIALIZATION_FAILED;
  }

  // The request without the two features: a copy of the create info and of its feature structs
  // (pEnabledFeatures, or a VkPhysicalDeviceFeatures2 in pNext). When the Features2 is not first in
  // the chain, the struct before it is the caller's, of a size not known here: it points at the
  // copy for the call and is restored after, so the caller's memory is as it was on return.
  VkDeviceCreateInfo request = *info;
  VkPhysicalDeviceFeatures features{};
  if (info->pEnabledFeatures != nullptr) {
    features = *info->pEnabledFeatures;
    drop_unused_features(features);
    request.pEnabledFeatures = &features;
  }
  VkPhysicalDeviceFeatures2 features2{};
  VkBaseInStructure* relinked = nullptr;
  const VkBaseInStructure* original = nullptr;
  const VkBaseInStructure* previous = nullptr;
  for (auto* s = static_cast<const VkBaseInStructure*>(info->pNext); s != nullptr; previous = s, s = s->pNext) {
    if (s->sType == VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2) {
      features2 = *reinterpret_cast<const VkPhysicalDeviceFeatures2*>(s);
      drop_unused_features(features2.features);
      if (previous == nullptr) {
        request.pNext = &features2;
      } else {
        relinked = const_cast<VkBaseInStructure*>(previous);
        original = relinked->pNext;
        relinked->pNext = reinterpret_cast<const VkBaseInStructure*>(&features2);
      }
      break;
    }
  }
  VkResult result = create(physical, &request, alloc, device);
  if (relinked != nullptr) {
    relinked->pNext = original;
  }
  if (result == VK_SUCCESS) {
    DeviceNext next{gdpa, reinterpret_cast<PFN_vkDestroyDevice>(gdpa(*device, "vkDestroyDevice"))};
    std::lock_guard lock(mutex);
    devices[key_of(*device)] = next;
  }
  return result;
}

VKAPI_ATTR void VKAPI_CALL DestroyDevice(VkDevice device, const VkAllocationCallbacks* alloc) {
  if (device == VK_NULL_HANDLE) {
    return;
  }
  DeviceNext next = next_of_device(device);
  {
    std::lock_guard lock(mutex);
    devices.erase(key_of(device));
  }
  if (next.destroy_device != nullptr) {
    next.destroy_device(device, alloc);
  }
}

}  // namespace

FPC_LAYER_EXPORT VKAPI_ATTR PFN_vkVoidFunction VKAPI_CALL vkGetDeviceProcAddr(VkDevice device, const char* name);

FPC_LAYER_EXPORT VKAPI_ATTR PFN_vkVoidFunction VKAPI_CALL vkGetInstanceProcAddr(VkInstance instance, const char* name) {
#define FPC_INTERCEPT(fn)                             \
  if (std::strcmp(name, "vk" #fn) == 0) {             \
    return reinterpret_cast<PFN_vkVoidFunction>(&fn); \
  }
  FPC_INTERCEPT(CreateInstance)
  FPC_INTERCEPT(DestroyInstance)
  FPC_INTERCEPT(CreateDevice)
  FPC_INTERCEPT(DestroyDevice)
  FPC_INTERCEPT(GetPhysicalDeviceFeatures)
  FPC_INTERCEPT(GetPhysicalDeviceFeatures2)
  FPC_INTERCEPT(GetPhysicalDeviceFeatures2KHR)
#undef FPC_INTERCEPT
  if (std::strcmp(name, "vkGetInstanceProcAddr") == 0) {
    return reinterpret_cast<PFN_vkVoidFunction>(&vkGetInstanceProcAddr);
  }
  if (std::strcmp(name, "vkGetDeviceProcAddr") == 0) {
    return reinterpret_cast<PFN_vkVoidFunction>(&vkGetDeviceProcAddr);
  }
  if (instance == VK_NULL_HANDLE) {
    return nullptr;
  }
  InstanceNext next = next_of_instance(instance);
  return next.gipa == nullptr ? nullptr : next.gipa(instance, name);
}

FPC_LAYER_EXPORT VKAPI_ATTR PFN_vkVoidFunction VKAPI_CALL vkGetDeviceProcAddr(VkDevice device, const char* name) {
  if (std::strcmp(name, "vkGetDeviceProcAddr") == 0) {
    return reinterpret_cast<PFN_vkVoidFunction>(&vkGetDeviceProcAddr);
  }
  if (std::strcmp(name, "vkDestroyDevice") == 0) {
    return reinterpret_cast<PFN_vkVoidFunction>(&DestroyDevice);
  }
  DeviceNext next = next_of_device(device);
  return next.gdpa == nullptr ? nullptr : next.gdpa(device, name);
}

// The loader's interface negotiation (loader interface version 2: the two entry points above).
FPC_LAYER_EXPORT VKAPI_ATTR VkResult VKAPI_CALL
vkNegotiateLoaderLayerInterfaceVersion(VkNegotiateLayerInterface* version) {
  if (version == nullptr || version->sType != LAYER_NEGOTIATE_INTERFACE_STRUCT) {
    return VK_ERROR_INITIALIZATION_FAILED;
  }
  if (version->loaderLayerInterfaceVersion > 2) {
    version->loaderLayerInterfaceVersion = 2;
  }
  version->pfnGetInstanceProcAddr = &vkGetInstanceProcAddr;
  version->pfnGetDeviceProcAddr = &vkGetDeviceProcAddr;
  version->pfnGetPhysicalDeviceProcAddr = nullptr;
  return VK_SUCCESS;
}
