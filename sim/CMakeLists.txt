# burdencal_sim: materials (card), contact sub-models, the DEM world and the lab scenarios.
find_package(OpenMP REQUIRED)
add_library(burdencal_sim src/card.cpp src/clump.cpp src/contact.cpp src/world.cpp src/world_state.cpp src/scenarios.cpp src/liggghts.cpp src/heap.cpp src/vtk.cpp src/step_restitution.cpp)
target_include_directories(burdencal_sim PUBLIC include)
target_link_libraries(burdencal_sim PUBLIC burdencal_io Eigen3::Eigen PRIVATE OpenMP::OpenMP_CXX NLopt::nlopt)
# The pair kernel (World::PairKernel) is a loop over contacts that must vectorise, one contact
# per SIMD lane:
#  -fno-math-errno     sqrt sets no errno, so it is the bare instruction;
#  -fno-trapping-math  no FP traps are used, so both sides of a choice may be computed;
#  -fvect-cost-model=dynamic  -O3's cost model (-O2's refuses loops that need an epilogue);
#  -ffp-contract=off   no contraction into FMA, so the kernel's clones (AVX-512, AVX2,
#                      baseline) and machines with and without FMA give the same bits.
target_compile_options(burdencal_sim PRIVATE -fno-math-errno -fno-trapping-math
                       -fvect-cost-model=dynamic -ffp-contract=off)
# The DEM's own optimisation level when it must differ from the build type's: CI's sanitized
# build compiles everything at -O0 (its compile is CI's second-longest stage) but the DEM at -O1,
# whose loops run ten times slower at -O0 (the CLI's cone-heap test: 338 s against 27 s at -O1).
set(BURDENCAL_SIM_OPT "" CACHE STRING
    "extra optimisation flag for burdencal_sim (e.g. -O1), empty for the build type's")
if(BURDENCAL_SIM_OPT)
  target_compile_options(burdencal_sim PRIVATE ${BURDENCAL_SIM_OPT})
endif()
