# olivia_sim: the synthetic social world, its sensors, the teacher, data sets, metrics, baselines.
olivia_library(olivia_sim)
target_link_libraries(olivia_sim PUBLIC olivia_model Eigen3::Eigen nlohmann_json::nlohmann_json PRIVATE ${OpenCV_LIBS})
target_include_directories(olivia_sim SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# Where the replay families find the real recordings when $OLIVIA_REAL_WALKERS is unset (replay.hpp).
target_compile_definitions(olivia_sim PRIVATE OLIVIA_REAL_WALKERS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data/real-walkers")
