// Shared helpers of the nanobind module: array conversions without copies.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <Eigen/Core>

#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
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

void add_surface(nb::module_& m);
void add_points(nb::module_& m);
void add_alignment(nb::module_& m);
void add_prepare(nb::module_& m);

}  // namespace surfalign::bindings
