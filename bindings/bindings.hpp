// Shared helpers of the nanobind module: array conversions without copies.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace surfalign::bindings {

namespace nb = nanobind;

using CoordsIn = nb::ndarray<const double, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using VectorIn = nb::ndarray<const double, nb::shape<-1>, nb::c_contig, nb::device::cpu>;

inline std::vector<Eigen::Vector3d> to_points(const CoordsIn& a) {
  std::vector<Eigen::Vector3d> out(a.shape(0));
  const double* p = a.data();
  for (size_t i = 0; i < out.size(); ++i) out[i] = {p[3 * i], p[3 * i + 1], p[3 * i + 2]};
  return out;
}

inline std::vector<double> to_vector(const VectorIn& a) {
  return std::vector<double>(a.data(), a.data() + a.shape(0));
}

// Moves a std::vector into a NumPy array owned by a capsule (no copy).
template <typename T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T>&& v, std::initializer_list<size_t> shape) {
  auto* heap = new std::vector<T>(std::move(v));
  nb::capsule owner(heap, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return nb::ndarray<nb::numpy, T>(heap->data(), shape, owner);
}

// Keyword options read through one of the engine's option tables (align_option_fields,
// prepare_option_fields), so neither the bindings nor the CLIs repeat a default. A bool
// is no number here and a float no int: top_k=2.5 or d_max=True is a mistake. `kind`
// names the options in messages ("alignment", "preparation").
template <typename Field, typename = void>
struct has_text_field : std::false_type {};
template <typename Field>
struct has_text_field<Field, std::void_t<decltype(&Field::text)>> : std::true_type {};

template <typename Options, typename Field>
Options options_from_kwargs(const nb::kwargs& kw, const std::vector<Field>& fields,
                            const char* kind) {
  Options o;
  for (auto [k, v] : kw) {
    const std::string name = nb::cast<std::string>(k);
    const auto f = std::find_if(fields.begin(), fields.end(),
                                [&](const Field& x) { return name == x.name; });
    if (f == fields.end())
      throw nb::type_error(("unknown " + std::string(kind) + " option '" + name + "'").c_str());
    bool ok = false;
    const bool is_bool = nb::isinstance<nb::bool_>(v);
    if (f->real && !is_bool) ok = nb::try_cast(v, o.*(f->real), true);
    if (f->integer && !is_bool && nb::isinstance<nb::int_>(v)) {
      ok = nb::try_cast(v, o.*(f->integer), false);
      if (!ok) {  // an int all the same: "must be an int" would send the caller astray
        // the bound of a C int on the side the number is beyond, in the words of the
        // Python checks (align.whole_number): "must be at least -2147483648, not -1e11"
        const bool negative = PyObject_RichCompareBool(v.ptr(), nb::int_(0).ptr(), Py_LT) == 1;
        const std::string bound =
            negative ? "at least " + std::to_string(std::numeric_limits<int>::min())
                     : "at most " + std::to_string(std::numeric_limits<int>::max());
        throw nb::value_error((std::string(kind) + " option '" + name + "' must be " + bound +
                               ", not " + nb::repr(v).c_str()).c_str());
      }
    }
    if (f->boolean && is_bool) ok = nb::try_cast(v, o.*(f->boolean), false);
    if constexpr (has_text_field<Field>::value) {
      if (f->text && nb::isinstance<nb::str>(v)) ok = nb::try_cast(v, o.*(f->text), false);
    }
    if (!ok) {
      const char* want = f->real ? "a number" : f->integer ? "an int" : f->boolean ? "True or False" : "a string";
      throw nb::type_error((std::string(kind) + " option '" + name + "' must be " + want + ", not " +
                            nb::repr(v).c_str()).c_str());
    }
  }
  validate(o);
  return o;
}

// The options as a dict by the table's names.
template <typename Options, typename Field>
nb::dict options_as_dict(const Options& o, const std::vector<Field>& fields) {
  nb::dict d;
  for (const Field& f : fields) {
    if (f.real) d[f.name] = o.*(f.real);
    if (f.integer) d[f.name] = o.*(f.integer);
    if (f.boolean) d[f.name] = o.*(f.boolean);
    if constexpr (has_text_field<Field>::value) {
      if (f.text) d[f.name] = o.*(f.text);
    }
  }
  return d;
}

void add_surface(nb::module_& m);
void add_points(nb::module_& m);
void add_alignment(nb::module_& m);
void add_prepare(nb::module_& m);
void add_atom_files(nb::module_& m);

}  // namespace surfalign::bindings
