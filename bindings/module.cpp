// surfalign._engine: the private nanobind module over the C++ engine. One add_<stage>
// per file; engine exceptions map to Python's (invalid_argument -> ValueError,
// runtime_error -> RuntimeError) by nanobind's built-in translators.
#include "bindings.hpp"

NB_MODULE(_engine, m) {
  m.doc() = "surfalign C++ engine (private; use the surfalign package)";
  m.attr("__version__") = SURFALIGN_VERSION;
  surfalign::bindings::add_surface(m);
  surfalign::bindings::add_points(m);
  surfalign::bindings::add_alignment(m);
}
