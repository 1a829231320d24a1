find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)

hs_add_library(hs_sim
  SOURCES
    correspondence.cpp
    hand_body.cpp
    hand_posture.cpp
    hand_shape.cpp
    isosurface.cpp
    hand_coverage.cpp
    render_preview.cpp
    rig_renderer.cpp
    rig_truth.cpp
    scan_artefacts.cpp
    subject_generator.cpp
    template_builder.cpp
  PUBLIC_DEPS hs_capture hs_model hs_core opencv_core
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs)
