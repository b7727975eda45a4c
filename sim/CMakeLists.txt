# olivia_sim: the synthetic social world, its sensors, the teacher, data sets, metrics, baselines.
olivia_library(olivia_sim)
target_link_libraries(olivia_sim PUBLIC olivia_model Eigen3::Eigen nlohmann_json::nlohmann_json PRIVATE ${OpenCV_LIBS})
target_include_directories(olivia_sim SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
