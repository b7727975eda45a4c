# Google Benchmark programs; results and commands go in BENCHMARKS.md.
file(GLOB _bench_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(_src ${_bench_srcs})
  get_filename_component(_name ${_src} NAME_WE)
  add_executable(${_name} ${_src})
  target_link_libraries(${_name} PRIVATE benchmark::benchmark olivia_model olivia_sim olivia_server)
  olivia_target_defaults(${_name})
endforeach()

# Plan-body frames of real camera and LiDAR sizes for bench/load/robots.sh (FRAMES=...);
# not a benchmark itself, so not in the glob above.
add_executable(make_frames make_frames.cpp)
target_link_libraries(make_frames PRIVATE olivia_sim olivia_model)
olivia_target_defaults(make_frames)
