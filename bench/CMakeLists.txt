# Benchmarks: report throughput, never assert it (DEVELOPERS.md, "Standards").
add_executable(bench_track bench_track.cpp)
target_link_libraries(bench_track PRIVATE burdencal_datasets burdencal_imaging)
