# olivia_base (model/base): the error base, base64, SHA-256 and durable writes that every
# library uses; below olivia_model, so the store and the client need nothing of PCL or OpenCV.
add_subdirectory(base)

# olivia_model: the neural core (ops, optimiser, safetensors), SC-CLIP encoders,
# tokenizer, preprocessing, TPN/TSM, controller and the inference pipeline.
find_package(PCL 1.12 REQUIRED COMPONENTS common io filters)
find_package(OpenMP)

olivia_library(olivia_model)
target_link_libraries(olivia_model
  PUBLIC olivia_base Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE ${OpenCV_LIBS} ${PCL_LIBRARIES})
target_include_directories(olivia_model SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS} ${PCL_INCLUDE_DIRS})
target_compile_definitions(olivia_model PRIVATE ${PCL_DEFINITIONS} EIGEN_NO_DEBUG)
# Eigen's matrix products use OpenMP threads (olivia::model::set_num_threads).
if(OpenMP_CXX_FOUND)
  target_link_libraries(olivia_model PUBLIC OpenMP::OpenMP_CXX)
endif()
