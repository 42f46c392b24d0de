// A bound on a square root without taking it (private): the SES query compares many
// distances with the best so far, and a square root's latency is that of several
// multiplications, which a branch on it waits for.
#pragma once

namespace surfalign::detail {

// Whether sqrt(d2), correctly rounded, is >= bound for certain, from d2 alone: where d2
// exceeds bound² by more than the rounding of bound · bound and of the margin, the exact
// root exceeds the bound, and rounding the root cannot take it below the representable
// bound. False near the bound (and for NaN): the caller takes the root and compares.
// For a bound of 0 or at least 1e-150 (bound² a normal number, its rounding relative);
// the SES query's bounds are distances in Å, 0 or far above that.
inline bool root_surely_not_below(double d2, double bound) { return d2 > bound * bound * (1.0 + 1e-14); }

}  // namespace surfalign::detail
