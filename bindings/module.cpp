// surfalign._engine: the private nanobind module over the C++ engine. One add_<stage>
// per file. Every engine exception reaches Python through the one translator below, so
// the package (and the CLI's one-line errors) sees a small, fixed set of types.
#include <exception>
#include <limits>
#include <new>
#include <stdexcept>
#include <string>

#include "bindings.hpp"

namespace {

// Bad input (out-of-range options, degenerate molecules) -> ValueError; out of memory ->
// MemoryError; a broken engine invariant -> RuntimeError saying it is a bug; any other
// failure (METIS, Embree, a file that cannot be written) -> RuntimeError as it is.
void translate_engine_errors(const std::exception_ptr& p, void*) {
  try {
    std::rethrow_exception(p);
  } catch (const nanobind::python_error&) {
    throw;  // a Python exception passing through: nanobind restores it
  } catch (const nanobind::builtin_exception&) {
    throw;  // nanobind's own (TypeError, StopIteration, ...): its translator
  } catch (const std::invalid_argument& e) {
    PyErr_SetString(PyExc_ValueError, e.what());
  } catch (const std::bad_alloc&) {
    PyErr_SetString(PyExc_MemoryError, "out of memory in the surfalign engine");
  } catch (const std::logic_error& e) {
    const std::string text = std::string("internal error in the surfalign engine (please "
                                         "report it): ") + e.what();
    PyErr_SetString(PyExc_RuntimeError, text.c_str());
  } catch (const std::exception& e) {
    PyErr_SetString(PyExc_RuntimeError, e.what());
  }
}

}  // namespace

NB_MODULE(_engine, m) {
  m.doc() = "surfalign C++ engine (private; use the surfalign package)";
  m.attr("__version__") = SURFALIGN_VERSION;
  // The largest whole number the engine takes (its options and counts are C ints): the
  // one place the Python side reads that bound from.
  m.attr("INT_MAX") = std::numeric_limits<int>::max();
  // thread_count's argument, wider so that it states its bound of any count given
  m.attr("LLONG_MAX") = std::numeric_limits<long long>::max();
  nanobind::register_exception_translator(translate_engine_errors);
  surfalign::bindings::add_surface(m);
  surfalign::bindings::add_points(m);
  surfalign::bindings::add_prepare(m);
  surfalign::bindings::add_alignment(m);
  surfalign::bindings::add_atom_files(m);
}
