find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)

hs_add_library(hs_sim
  SOURCES
    correspondence.cpp
    hand_body.cpp
    hand_posture.cpp
    hand_shape.cpp
    isosurface.cpp
    render_preview.cpp
    rig_renderer.cpp
    rig_truth.cpp
    scan_artefacts.cpp
    subject_generator.cpp
    template_builder.cpp
  PUBLIC_DEPS hs_capture hs_model hs_core opencv_core
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs)
# Not in a unity batch: its Impl holds types of its anonymous namespace, which GCC reports
# (-Wsubobject-linkage) when the file is included into another rather than compiled itself.
set_source_files_properties(rig_renderer.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)

# The calibration board in the simulated rig (issue 5): its own target so that
# hs_sim does not pull in the calibration library.
hs_add_library(hs_sim_board
  SOURCES board_renderer.cpp
  PUBLIC_DEPS hs_capture_calibration hs_capture hs_core opencv_core
  PRIVATE_DEPS opencv_imgproc)
