find_package(Python 3.9 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

nanobind_add_module(_engine NB_STATIC
  module.cpp
  surface.cpp
  points.cpp
  alignment.cpp
  prepare.cpp
  atom_files.cpp
)
target_link_libraries(_engine PRIVATE surfalign_engine)
install(TARGETS _engine LIBRARY DESTINATION surfalign)
