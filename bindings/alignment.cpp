// Bindings of the alignment stage. A prepared molecule crosses as a dict of NumPy arrays
// (keys as in SurfaceDescriptor); options are keyword arguments named as in AlignOptions,
// read through the engine's option table, so no default is repeated here.
#include "bindings.hpp"

#include "surfalign/alignment.hpp"
#include "surfalign/prepare.hpp"

#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include <algorithm>

namespace surfalign::bindings {

namespace {

using IntsIn = nb::ndarray<const int32_t, nb::shape<-1>, nb::c_contig, nb::device::cpu>;
using TransformIn = nb::ndarray<const double, nb::shape<4, 4>, nb::c_contig, nb::device::cpu>;
using TransformsIn = nb::ndarray<const double, nb::shape<-1, 4, 4>, nb::c_contig, nb::device::cpu>;

constexpr const char* kKeys[] = {"points",    "normals",       "point_class", "potential",
                                 "lipophilicity", "shape_index", "atom_xyz",    "atom_type",
                                 "ses_atoms", "ses_radii", "probe_radius", "point_area"};

std::string key_list() {
  std::string s;
  for (const char* k : kKeys) s += (s.empty() ? "" : ", ") + std::string(k);
  return s;
}

// Fills out from d[key] when the key is present and not None; converts dtype and layout
// as NumPy would (a float32 or Fortran-ordered array is copied), refuses other shapes.
template <typename A>
bool lookup(const nb::dict& d, const char* key, const std::string& what, const char* expected, A* out) {
  if (!d.contains(key)) return false;
  nb::handle h = d[key];
  if (h.is_none()) return false;
  if (!nb::try_cast(h, *out, true))
    throw std::invalid_argument(what + "'s '" + key + "' must be " + expected);
  return true;
}

SurfaceDescriptor descriptor_of(nb::handle h, const std::string& what) {
  // A bound SurfaceDescriptor (or PreparedSurface) crosses whole, fingerprint and all.
  if (nb::isinstance<SurfaceDescriptor>(h)) return nb::cast<const SurfaceDescriptor&>(h);
  if (nb::isinstance<PreparedSurface>(h)) return nb::cast<const PreparedSurface&>(h).descriptor;
  if (!nb::isinstance<nb::dict>(h))
    throw std::invalid_argument(what + " must be a PreparedSurface, SurfaceDescriptor or dict");
  const nb::dict d = nb::borrow<nb::dict>(h);
  for (auto [k, v] : d) {
    std::string key;
    if (!nb::try_cast(k, key) ||
        std::none_of(std::begin(kKeys), std::end(kKeys), [&](const char* s) { return key == s; }))
      throw std::invalid_argument(what + " has an unknown key " + nb::repr(k).c_str() +
                                  "; the keys are " + key_list());
  }
  SurfaceDescriptor s;
  CoordsIn xyz;
  VectorIn values;
  IntsIn ints;
  if (!lookup(d, "points", what, "an (n, 3) float64 array", &xyz))
    throw std::invalid_argument(what + " has no 'points'");
  s.points = to_points(xyz);
  if (lookup(d, "normals", what, "an (n, 3) float64 array", &xyz)) s.normals = to_points(xyz);
  if (lookup(d, "atom_xyz", what, "an (m, 3) float64 array", &xyz)) s.atom_xyz = to_points(xyz);
  if (lookup(d, "point_class", what, "an (n,) int32 array", &ints))
    s.point_class.assign(ints.data(), ints.data() + ints.shape(0));
  if (lookup(d, "atom_type", what, "an (m,) int32 array", &ints))
    s.atom_type.assign(ints.data(), ints.data() + ints.shape(0));
  if (lookup(d, "potential", what, "an (n,) float64 array", &values)) s.potential = to_vector(values);
  if (lookup(d, "lipophilicity", what, "an (n,) float64 array", &values)) s.lipophilicity = to_vector(values);
  if (lookup(d, "shape_index", what, "an (n,) float64 array", &values)) s.shape_index = to_vector(values);
  if (lookup(d, "ses_atoms", what, "an (a, 3) float64 array", &xyz)) s.ses_atoms = to_points(xyz);
  if (lookup(d, "ses_radii", what, "an (a,) float64 array", &values)) s.ses_radii = to_vector(values);
  if (lookup(d, "point_area", what, "an (n,) float64 array", &values)) s.point_area = to_vector(values);
  lookup(d, "probe_radius", what, "a number (Å)", &s.probe_radius);
  return s;
}

AlignOptions options_of(const nb::kwargs& kw) {
  return options_from_kwargs<AlignOptions>(kw, align_option_fields(), "alignment");
}

nb::dict options_to_dict(const AlignOptions& o) { return options_as_dict(o, align_option_fields()); }

// A row-major 4 × 4 at data.
Eigen::Matrix4d transform_at(const double* data) {
  Eigen::Matrix4d m;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) m(i, j) = data[4 * i + j];
  return m;
}

Eigen::Matrix4d transform_of(const TransformIn& t) { return transform_at(t.data()); }

// A probe as an Aligner method reads it: a bound SurfaceDescriptor or PreparedSurface in
// place (both are read-only from Python, so the GIL may be released while it is read;
// no copy per call, and a screen makes thousands), anything else converted by
// descriptor_of.
class ProbeArg {
 public:
  ProbeArg(nb::handle h, const std::string& what) {
    if (nb::isinstance<SurfaceDescriptor>(h)) {
      p_ = &nb::cast<const SurfaceDescriptor&>(h);
    } else if (nb::isinstance<PreparedSurface>(h)) {
      p_ = &nb::cast<const PreparedSurface&>(h).descriptor;
    } else {
      copy_ = descriptor_of(h, what);
      p_ = &copy_;
    }
  }
  const SurfaceDescriptor& get() const { return *p_; }

 private:
  SurfaceDescriptor copy_;
  const SurfaceDescriptor* p_ = nullptr;
};

nb::dict alignment_to_dict(Alignment&& a) {
  std::vector<double> t(16);
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) t[4 * i + j] = a.transform(i, j);
  const size_t k = a.matched.size();
  std::vector<int32_t> pairs(2 * k);
  for (size_t i = 0; i < k; ++i) {
    pairs[2 * i] = a.matched[i].first;
    pairs[2 * i + 1] = a.matched[i].second;
  }
  nb::dict d;
  d["transform"] = to_numpy(std::move(t), {4, 4});
  d["score"] = a.score;
  d["rmsd"] = a.rmsd;
  d["n_matched"] = a.n_matched;
  d["matched_weight"] = a.matched_weight;
  d["matched"] = to_numpy(std::move(pairs), {k, 2});
  d["start"] = a.start;
  d["start_kind"] = a.start_kind;
  d["iterations"] = a.iterations;
  d["surface_iterations"] = a.surface_iterations;
  d["surface_pairs"] = a.surface_pairs;
  d["surface_rmsd"] = a.surface_rmsd;
  d["similarity"] = a.similarity;
  d["tversky"] = a.tversky;
  d["surface_similarity"] = a.surface_similarity;
  d["surface_tversky"] = a.surface_tversky;
  d["volume_similarity"] = a.volume_similarity;
  d["volume_tversky"] = a.volume_tversky;
  d["colour_similarity"] = a.colour_similarity;
  d["colour_tversky"] = a.colour_tversky;
  d["volume_steps"] = a.volume_steps;
  d["probe_coverage"] = a.probe_coverage;
  d["reference_coverage"] = a.reference_coverage;
  return d;
}

nb::list alignments_to_list(std::vector<Alignment>&& v) {
  nb::list out;
  for (Alignment& a : v) out.append(alignment_to_dict(std::move(a)));
  return out;
}

const char* kDescriptorDoc =
    "A molecule is a dict of NumPy arrays: points (n, 3) float64 (required), normals\n"
    "(n, 3) float64, point_class (n,) int32 (bits of point_class_bits()), potential,\n"
    "lipophilicity, shape_index (n,) float64, atom_xyz (m, 3) float64 (heavy atoms, for\n"
    "the starts), atom_type (m,) int32 (atoms may correspond when equal), ses_atoms (a, 3)\n"
    "and ses_radii (a,) float64 and probe_radius (Å; the atoms the SES was built from, for\n"
    "the last refinement and the final score), point_area (n,) float64 (Å²); absent or\n"
    "None means not used. Options are keywords named as in align_defaults(), whose values\n"
    "are the defaults (documented in surfalign/alignment.hpp). Each alignment is a dict:\n"
    "transform (4, 4) float64 applied to the probe, score, rmsd (Å), n_matched,\n"
    "matched_weight (the score's k), matched (k, 2) int32 (reference point, probe\n"
    "point), start, start_kind, iterations, surface_iterations, surface_pairs,\n"
    "surface_rmsd (Å, of the probe's points on the reference's SES at transform; NaN:\n"
    "none), similarity and tversky (the final score: the weighted mean of\n"
    "surface_, volume_ and colour_similarity or _tversky, each also given),\n"
    "probe_coverage, reference_coverage (see surface_overlap), volume_steps (of the\n"
    "volume ascent that reached the pose; 0: not climbed).";

// A one-shot function of (reference, probe, transform, options) run with the GIL released.
template <typename F>
auto with_pose(nb::handle reference, nb::handle probe, const TransformIn& transform,
               const nb::kwargs& kw, F&& f) {
  const AlignOptions o = options_of(kw);
  SurfaceDescriptor r = descriptor_of(reference, "the reference");
  SurfaceDescriptor p = descriptor_of(probe, "the probe");
  const Eigen::Matrix4d t = transform_of(transform);
  nb::gil_scoped_release release;
  return f(r, p, t, o);
}

// Aligner::match and Aligner::refine: a probe and a starting pose in, one alignment out.
template <Alignment (Aligner::*method)(const SurfaceDescriptor&, const Eigen::Matrix4d&) const>
nb::dict pose_method(const Aligner& self, nb::handle probe, const TransformIn& transform) {
  const ProbeArg p(probe, "the probe");
  const Eigen::Matrix4d t = transform_of(transform);
  Alignment a;
  {
    nb::gil_scoped_release release;
    a = (self.*method)(p.get(), t);
  }
  return alignment_to_dict(std::move(a));
}

}  // namespace

void add_alignment(nb::module_& m) {
  static const std::string align_doc =
      std::string("Up to top_k distinct alignments of probe onto reference, best first (Baum &\n"
                  "Hege 2006: clique and principal-axes starts, greedy point matching with\n"
                  "Kabsch refits).\n") + kDescriptorDoc;
  m.def(
      "align_surfaces",
      [](nb::handle reference, nb::handle probe, const nb::kwargs& kw) {
        const AlignOptions o = options_of(kw);
        SurfaceDescriptor r = descriptor_of(reference, "the reference");
        SurfaceDescriptor p = descriptor_of(probe, "the probe");
        std::vector<Alignment> out;
        {
          nb::gil_scoped_release release;
          out = align_surfaces(r, p, o);
        }
        return alignments_to_list(std::move(out));
      },
      nb::arg("reference"), nb::arg("probe"), nb::arg("options"), align_doc.c_str());

  m.def(
      "match_points",
      [](nb::handle reference, nb::handle probe, const TransformIn& transform,
         const nb::kwargs& kw) {
        return alignment_to_dict(with_pose(reference, probe, transform, kw, [](auto&... a) {
          return match_points(a...);
        }));
      },
      nb::arg("reference"), nb::arg("probe"), nb::arg("transform"), nb::arg("options"),
      "One matching of the probe, moved by transform (4, 4), onto the reference, no refit:\n"
      "the score of a given pose. Same dicts and options as align_surfaces.");

  m.def(
      "surface_overlap",
      [](nb::handle reference, nb::handle probe, const TransformIn& transform,
         const nb::kwargs& kw) {
        const SurfaceOverlap v = with_pose(reference, probe, transform, kw, [](auto&... a) {
          return surface_overlap(a...);
        });
        nb::dict d;
        d["reference_area"] = v.reference_area;
        d["probe_area"] = v.probe_area;
        d["probe_on_reference"] = v.probe_on_reference;
        d["shared_area"] = v.shared_area;
        d["similarity"] = v.similarity;
        d["tversky"] = v.tversky;
        d["contact_rmsd"] = v.contact_rmsd;
        return d;
      },
      nb::arg("reference"), nb::arg("probe"), nb::arg("transform"), nb::arg("options"),
      "The surface terms of the final score of the probe moved by transform (4, 4): areas\n"
      "(Å²), the probe's area on the reference's surface, the shared area, similarity\n"
      "(symmetric) and tversky (probe-weighted), contact_rmsd (Å; NaN: no point on the\n"
      "reference's surface); the formula is in surfalign/alignment.hpp.\n"
      "The reference needs ses_atoms.");

  m.def(
      "volume_overlap",
      [](nb::handle reference, nb::handle probe, const TransformIn& transform,
         const nb::kwargs& kw) {
        const VolumeOverlap v = with_pose(reference, probe, transform, kw, [](auto&... a) {
          return volume_overlap(a...);
        });
        nb::dict d;
        d["reference_volume"] = v.reference_volume;
        d["probe_volume"] = v.probe_volume;
        d["volume_overlap"] = v.volume_overlap;
        d["reference_colour"] = v.reference_colour;
        d["probe_colour"] = v.probe_colour;
        d["colour_overlap"] = v.colour_overlap;
        d["volume_similarity"] = v.volume_similarity;
        d["volume_tversky"] = v.volume_tversky;
        d["colour_similarity"] = v.colour_similarity;
        d["colour_tversky"] = v.colour_tversky;
        return d;
      },
      nb::arg("reference"), nb::arg("probe"), nb::arg("transform"), nb::arg("options"),
      "The volume and colour terms of the final score of the probe moved by transform\n"
      "(4, 4): Gaussian self-overlaps and overlap (Å³) of the heavy atoms and of the\n"
      "features, and their similarity (Tanimoto) and tversky; the formula is in\n"
      "surfalign/alignment.hpp. Colour needs ses_atoms and point_class.");

  m.def(
      "gaussian_pair_overlap",
      [](const VectorIn& d2) {
        const size_t n = d2.shape(0);
        std::vector<double> out(n);
        for (size_t i = 0; i < n; ++i) out[i] = gaussian_pair_overlap(d2(i));
        return to_numpy(std::move(out), {n});
      },
      nb::arg("d2"),
      "Per squared distance (Å²) the overlap (Å³) of two heavy atoms' Gaussians, the term\n"
      "the volume and colour sums add up (0 beyond their cut-off; surfalign/alignment.hpp).");

  m.def(
      "kabsch",
      [](const CoordsIn& target, const CoordsIn& moving, std::optional<VectorIn> weights) {
        const auto a = to_points(target), b = to_points(moving);
        const std::vector<double> w = weights ? to_vector(*weights) : std::vector<double>{};
        const Eigen::Matrix4d t = kabsch(a, b, w);
        std::vector<double> out(16);
        for (int i = 0; i < 4; ++i)
          for (int j = 0; j < 4; ++j) out[4 * i + j] = t(i, j);
        return to_numpy(std::move(out), {4, 4});
      },
      nb::arg("target"), nb::arg("moving"), nb::arg("weights") = nb::none(),
      "The proper rigid transform (4, 4) T minimising sum w |target - T moving|^2 (Kabsch).");

  m.def("align_defaults", [](const nb::kwargs& kw) { return options_to_dict(options_of(kw)); },
        "The alignment options and their defaults, by name; with options given, those\n"
        "replace the defaults after the engine's checks (ValueError naming the first bad\n"
        "one), as every call that takes them would check them.");

  m.def(
      "align_option_help",
      [] {
        nb::dict d;
        for (const AlignOptionField& f : align_option_fields()) d[f.name] = nb::make_tuple(f.help, f.unit);
        return d;
      },
      "Per alignment option, (one-line help, unit; '' for counts, switches, pure numbers).");

  m.def(
      "point_class_bits",
      [] {
        nb::dict d;
        d["donor"] = static_cast<int>(point_donor);
        d["acceptor"] = static_cast<int>(point_acceptor);
        d["cation"] = static_cast<int>(point_cation);
        d["anion"] = static_cast<int>(point_anion);
        d["aromatic"] = static_cast<int>(point_aromatic);
        d["apolar"] = static_cast<int>(point_apolar);
        d["polar_h"] = static_cast<int>(point_polar_h);
        return d;
      },
      "The bits of a descriptor's point_class.");

  m.def("classes_compatible", &classes_compatible, nb::arg("a"), nb::arg("b"),
        "Whether points of these classes may be matched (the rule in surfalign/alignment.hpp).");

  static const std::string aligner_doc =
      std::string("Aligns many probes onto one reference, whose search structures are built once.\n"
                  "Aligner(reference, many_probes=False, **options); align() releases the GIL\n"
                  "and may run in several threads at once. many_probes=True also sets up the\n"
                  "cells of the reference's exact SES that every probe's fit and score query\n"
                  "(the same results, to the bit): worth its cost, about a dozen alignments'\n"
                  "time and some tens of MB, for a reference that meets tens of probes or more\n"
                  "(a screen's query), not for one Aligner per molecule of a series.\n") +
      kDescriptorDoc;
  nb::class_<Aligner>(m, "Aligner", aligner_doc.c_str())
      .def(
          "__init__",
          [](Aligner* self, nb::handle reference, bool many_probes, const nb::kwargs& kw) {
            const AlignOptions o = options_of(kw);
            SurfaceDescriptor r = descriptor_of(reference, "the reference");
            nb::gil_scoped_release release;
            new (self) Aligner(std::move(r), o);
            // here, before any align() can run on another thread
            if (many_probes) self->cache_reference_surface();
          },
          nb::arg("reference"), nb::kw_only(), nb::arg("many_probes") = false, nb::arg("options"))
      .def(
          "align",
          [](const Aligner& self, nb::handle probe) {
            const ProbeArg p(probe, "the probe");
            std::vector<Alignment> out;
            {
              nb::gil_scoped_release release;
              out = self.align(p.get());
            }
            return alignments_to_list(std::move(out));
          },
          nb::arg("probe"), "Up to top_k distinct alignments of probe, best first.")
      .def("match", pose_method<&Aligner::match>, nb::arg("probe"), nb::arg("transform"),
           "One matching under transform, no refit.")
      .def("refine", pose_method<&Aligner::refine>, nb::arg("probe"), nb::arg("transform"),
           "Matching and refit iterated from transform.")
      .def(
          "overlap",
          [](const Aligner& self, nb::handle probe, const TransformsIn& transforms) {
            const ProbeArg p(probe, "the probe");
            std::vector<Eigen::Matrix4d> ts(transforms.shape(0));
            for (size_t k = 0; k < ts.size(); ++k) ts[k] = transform_at(transforms.data() + 16 * k);
            std::vector<SurfaceOverlap> v;
            {
              nb::gil_scoped_release release;
              v = self.overlap(p.get(), ts);
            }
            const size_t n = v.size();
            std::vector<double> sim(n), tv(n), shared(n);
            for (size_t k = 0; k < n; ++k) {
              sim[k] = v[k].similarity;
              tv[k] = v[k].tversky;
              shared[k] = v[k].shared_area;
            }
            nb::dict d;
            d["similarity"] = to_numpy(std::move(sim), {n});
            d["tversky"] = to_numpy(std::move(tv), {n});
            d["shared_area"] = to_numpy(std::move(shared), {n});
            return d;
          },
          nb::arg("probe"), nb::arg("transforms"),
          "The surface term of the final score of probe under each transform (k, 4, 4): a\n"
          "dict of (k,) arrays similarity, tversky and shared_area (Å²), as surface_overlap\n"
          "gives them.")
      .def_prop_ro("options", [](const Aligner& self) { return options_to_dict(self.options()); })
      .def_prop_ro("n_points", [](const Aligner& self) { return self.reference().points.size(); });
}

}  // namespace surfalign::bindings
