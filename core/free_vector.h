#pragma once
// Lets a vector's memory go: `v = {}` would pick the initializer-list
// assignment, which keeps the capacity (and the pages).

namespace svodag {

template <class Vector>
void freeVector(Vector& v) {
  Vector().swap(v);
}

}  // namespace svodag
