# burdencal_sim: materials (card), contact sub-models, the DEM world and the lab scenarios.
find_package(OpenMP REQUIRED)
add_library(burdencal_sim src/card.cpp src/clump.cpp src/contact.cpp src/world.cpp src/scenarios.cpp src/liggghts.cpp src/heap.cpp src/vtk.cpp)
target_include_directories(burdencal_sim PUBLIC include)
target_link_libraries(burdencal_sim PUBLIC burdencal_io Eigen3::Eigen PRIVATE OpenMP::OpenMP_CXX NLopt::nlopt)
# sqrt needs no errno in the contact kernels: lets the compiler emit the bare instruction.
target_compile_options(burdencal_sim PRIVATE -fno-math-errno)
