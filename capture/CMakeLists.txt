# The capture library: camera interface, sim backend, rig, capture sets,
# quality gate (issue 5). Each camera SDK backend is its own target below and
# is skipped when its SDK is missing, so the build works without any of them.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(yaml-cpp REQUIRED)
find_package(PkgConfig REQUIRED)
option(HS_CAPTURE_ARAVIS "Build the Aravis (GenICam) backend when aravis-0.8 is found" ON)
option(HS_CAPTURE_V4L2 "Build the V4L2 backend when linux/videodev2.h is found" ON)
option(HS_CAPTURE_LIBCAMERA "Build the libcamera backend when libcamera is found" ON)

hs_add_library(hs_capture
  SOURCES
    camera.cpp
    sim_camera.cpp
    rig.cpp
    capture_set.cpp
    quality_gate.cpp
    hand_coverage.cpp
    rig_preview.cpp
  PUBLIC_DEPS hs_core opencv_core opencv_imgproc opencv_imgcodecs Threads::Threads
  PRIVATE_DEPS yaml-cpp)

# Aravis: GenICam cameras over GigE Vision / USB3 Vision.
if(HS_CAPTURE_ARAVIS)
  pkg_check_modules(ARAVIS IMPORTED_TARGET GLOBAL aravis-0.8)
endif()
if(ARAVIS_FOUND)
  hs_add_library(hs_capture_aravis
    SOURCES aravis/aravis_camera.cpp
    PUBLIC_DEPS hs_capture
    PRIVATE_DEPS PkgConfig::ARAVIS)
else()
  message(STATUS "capture: aravis backend not built (aravis-0.8 not found or HS_CAPTURE_ARAVIS=OFF)")
endif()

# V4L2: only the kernel UAPI header is needed (the ioctls are called directly).
include(CheckIncludeFileCXX)
if(HS_CAPTURE_V4L2)
  check_include_file_cxx(linux/videodev2.h HS_HAVE_VIDEODEV2)
endif()
if(HS_CAPTURE_V4L2 AND HS_HAVE_VIDEODEV2)
  hs_add_library(hs_capture_v4l2
    SOURCES v4l2/v4l2_camera.cpp v4l2/v4l2_io.cpp
    PUBLIC_DEPS hs_capture)
else()
  message(STATUS "capture: v4l2 backend not built (linux/videodev2.h not found or HS_CAPTURE_V4L2=OFF)")
endif()

# libcamera.
if(HS_CAPTURE_LIBCAMERA)
  pkg_check_modules(LIBCAMERA IMPORTED_TARGET libcamera)
endif()
if(LIBCAMERA_FOUND)
  hs_add_library(hs_capture_libcamera
    SOURCES libcamera/libcamera_camera.cpp libcamera/libcamera_io.cpp
    PUBLIC_DEPS hs_capture
    PRIVATE_DEPS PkgConfig::LIBCAMERA)
else()
  message(STATUS "capture: libcamera backend not built (libcamera not found or HS_CAPTURE_LIBCAMERA=OFF)")
endif()

# hs_capture_backends: RegisterAvailableBackends() for every backend built above.
hs_add_library(hs_capture_backends
  SOURCES backends.cpp
  PUBLIC_DEPS hs_capture)
foreach(backend aravis v4l2 libcamera)
  if(TARGET hs_capture_${backend})
    target_link_libraries(hs_capture_backends PUBLIC hs_capture_${backend})
    string(TOUPPER ${backend} upper)
    target_compile_definitions(hs_capture_backends PRIVATE HS_CAPTURE_HAVE_${upper}=1)
  endif()
endforeach()

# Rig calibration from ChArUco / chessboard images (issue 5): board detection,
# per-camera initialisation, joint bundle adjustment, calibration files, drift check.
add_subdirectory(calibration)
