# The engine: one static library for every pipeline stage, linked into the Python
# module and into the native executable.
add_library(surfalign_engine STATIC
  src/ses_distance.cpp
  src/marching_tetrahedra.cpp
  src/remesh.cpp
  src/surface.cpp
  src/mesh.cpp
  src/points.cpp
  src/face_graph.cpp
  src/metis_partition.cpp
  src/embree_scene.cpp
  src/starts.cpp
  src/matching.cpp
  src/alignment.cpp
  src/refine.cpp
  src/volume.cpp
  src/properties.cpp
  src/prepare.cpp
  src/validate.cpp
  src/atom_files.cpp
)
target_include_directories(surfalign_engine
  PUBLIC  ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_features(surfalign_engine PUBLIC cxx_std_17)
target_compile_definitions(surfalign_engine PUBLIC _USE_MATH_DEFINES
  SURFALIGN_VERSION="${PROJECT_VERSION}")
set_target_properties(surfalign_engine PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_options(surfalign_engine PRIVATE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wno-unused-parameter>)
target_link_libraries(surfalign_engine
  PUBLIC Eigen3::Eigen OpenMeshCore
  PRIVATE embree METIS::METIS Threads::Threads)
if(SURFALIGN_SANITIZE)
  # PUBLIC: the tests and the executable must be built and linked the same way. A
  # finding stops the program (no recovery), and libstdc++ checks its own bounds too.
  target_compile_options(surfalign_engine PUBLIC -fsanitize=${SURFALIGN_SANITIZE}
    -fno-sanitize-recover=all -fno-omit-frame-pointer)
  target_compile_definitions(surfalign_engine PUBLIC _GLIBCXX_ASSERTIONS)
  target_link_options(surfalign_engine PUBLIC -fsanitize=${SURFALIGN_SANITIZE})
endif()

add_executable(surfalign-engine cli/main.cpp cli/command.cpp cli/surface.cpp cli/points.cpp
  cli/align.cpp cli/input.cpp cli/json.cpp cli/output.cpp cli/prepare.cpp)
target_link_libraries(surfalign-engine PRIVATE surfalign_engine)
if(SKBUILD)
  install(TARGETS surfalign-engine RUNTIME DESTINATION "${SKBUILD_SCRIPTS_DIR}")
endif()
