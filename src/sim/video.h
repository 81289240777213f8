// Episode videos (MP4, H.264 through libav; MPEG-4 part 2 when libx264 is absent) and contact
// sheets (PNG grids). libav is ~130 libraries, so MP4 writing lives in the module
// libfpc_video.so, loaded on first use (core/module.h).
#pragma once

#include <string>
#include <vector>

#include "sim/renderer.h"

namespace fpc::sim {

// Writes frames (all the same size, even width and height) as an MP4 at fps, atomically.
void write_mp4(const std::string& path, const std::vector<Image>& frames, int fps);
// A grid of frames, `columns` wide, with 2-pixel white gutters, as PNG, atomically.
void write_contact_sheet(const std::string& path, const std::vector<Image>& frames, int columns);

}  // namespace fpc::sim

// The module's entry point: same contract as write_mp4, errors as exceptions.
extern "C" __attribute__((visibility("default"))) void fpc_video_write_mp4(const std::string& path,
                                                                           const std::vector<fpc::sim::Image>& frames,
                                                                           int fps);
