// Connected components by flood fill, for the meshes' face graphs (the corner table's
// and OpenMesh's): one traversal, so components are numbered and visited alike.
#pragma once

#include <vector>

namespace surfalign::detail {

// Component of each of the n nodes, numbered from 0 in the order of their lowest node;
// *count receives their number. neighbours(i, reach) calls reach(j) for each neighbour
// j of i; visit(i, component) is called once per node as the fill takes it (depth
// first, so sums taken there come out in the same order every time).
template <class Neighbours, class Visit>
std::vector<int> flood_fill(int n, Neighbours&& neighbours, Visit&& visit, int* count) {
  std::vector<int> comp(n, -1), stack;
  int id = 0;
  for (int seed = 0; seed < n; ++seed) {
    if (comp[seed] >= 0) continue;
    comp[seed] = id;
    stack.push_back(seed);
    while (!stack.empty()) {
      const int i = stack.back();
      stack.pop_back();
      visit(i, id);
      neighbours(i, [&](int j) {
        if (comp[j] < 0) {
          comp[j] = id;
          stack.push_back(j);
        }
      });
    }
    ++id;
  }
  if (count) *count = id;
  return comp;
}

}  // namespace surfalign::detail
