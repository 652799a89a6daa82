// Stand-in for the parts of CRS4's SpaceLand (SL) that SymVox's builder uses.
#pragma once
#include <algorithm>
#include <cmath>
#include <iostream>
#include <map>
#include <unordered_map>
#include <vector>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>
#include <tuple>
namespace sl {
using std::int16_t;
using std::int32_t;
using std::int64_t;
using std::int8_t;
using std::max;
using std::min;
using std::tie;
using std::uint16_t;
using std::uint32_t;
using std::uint64_t;
using std::uint8_t;
template <std::size_t N, class T>
struct fixed_size_point {
  T v[N]{};
  fixed_size_point() = default;
  fixed_size_point(T a, T b, T c) {
    v[0] = a;
    v[1] = b;
    v[2] = c;
  }
  T& operator[](std::size_t i) { return v[i]; }
  const T& operator[](std::size_t i) const { return v[i]; }
  fixed_size_point as_vector() const { return *this; }
  T* to_pointer() { return v; }
  const T* to_pointer() const { return v; }
#define SL_OP(op)                                                 \
  fixed_size_point operator op(const fixed_size_point& o) const { \
    fixed_size_point r;                                           \
    for (std::size_t i = 0; i < N; ++i) r.v[i] = v[i] op o.v[i];  \
    return r;                                                     \
  }                                                               \
  fixed_size_point operator op(T s) const {                       \
    fixed_size_point r;                                           \
    for (std::size_t i = 0; i < N; ++i) r.v[i] = v[i] op s;       \
    return r;                                                     \
  }                                                               \
  fixed_size_point& operator op##=(const fixed_size_point& o) {   \
    for (std::size_t i = 0; i < N; ++i) v[i] op## = o.v[i];       \
    return *this;                                                 \
  }                                                               \
  fixed_size_point& operator op##=(T s) {                         \
    for (std::size_t i = 0; i < N; ++i) v[i] op## = s;            \
    return *this;                                                 \
  }
  SL_OP(+)
  SL_OP(-)
  SL_OP(*)
  SL_OP(/)
#undef SL_OP
  fixed_size_point operator-() const {
    fixed_size_point r;
    for (std::size_t i = 0; i < N; ++i) r.v[i] = -v[i];
    return r;
  }
  bool operator==(const fixed_size_point& o) const { return std::equal(v, v + N, o.v); }
  T dot(const fixed_size_point& o) const {
    T s = 0;
    for (std::size_t i = 0; i < N; ++i) s += v[i] * o.v[i];
    return s;
  }
  fixed_size_point cross(const fixed_size_point& o) const {
    return {v[1] * o.v[2] - v[2] * o.v[1], v[2] * o.v[0] - v[0] * o.v[2],
            v[0] * o.v[1] - v[1] * o.v[0]};
  }
};
template <std::size_t N, class T>
fixed_size_point<N, T> operator*(T s, const fixed_size_point<N, T>& p) {
  return p * s;
}
template <std::size_t N, class T>
using fixed_size_vector = fixed_size_point<N, T>;
using point3f = fixed_size_point<3, float>;
using point3d = fixed_size_point<3, double>;
using vector3f = point3f;
using vector3d = point3d;
using color3f = point3f;
template <class T>
struct aabox3 {
  fixed_size_point<3, T> c[2];
  fixed_size_point<3, T>& operator[](int i) { return c[i]; }
  const fixed_size_point<3, T>& operator[](int i) const { return c[i]; }
  void to_empty() {
    for (int i = 0; i < 3; ++i) {
      c[0][i] = T(1e30);
      c[1][i] = T(-1e30);
    }
  }
  void merge(const fixed_size_point<3, T>& p) {
    for (int i = 0; i < 3; ++i) {
      c[0][i] = std::min(c[0][i], p[i]);
      c[1][i] = std::max(c[1][i], p[i]);
    }
  }
  fixed_size_point<3, T> center() const { return (c[0] + c[1]) * T(0.5); }
  fixed_size_point<3, T> half_side_lengths() const { return (c[1] - c[0]) * T(0.5); }
  bool contains(const fixed_size_point<3, T>& p) const {
    for (int i = 0; i < 3; ++i)
      if (p[i] < c[0][i] || p[i] > c[1][i]) return false;
    return true;
  }
};
using aabox3f = aabox3<float>;
using aabox3d = aabox3<double>;
template <class To>
struct conv_to {
  template <class From>
  static To from(const From& f) {
    To t;
    convert(t, f);
    return t;
  }
  template <class A, class B>
  static void convert(fixed_size_point<3, A>& t, const fixed_size_point<3, B>& f) {
    for (int i = 0; i < 3; ++i) t[i] = A(f[i]);
  }
  template <class A, class B>
  static void convert(aabox3<A>& t, const aabox3<B>& f) {
    for (int b = 0; b < 2; ++b) convert(t[b], f[b]);
  }
};
struct time_duration {
  int64_t us = 0;
  int64_t as_microseconds() const { return us; }
  time_duration operator-(time_duration o) const { return {us - o.us}; }
  time_duration operator+(time_duration o) const { return {us + o.us}; }
  time_duration& operator+=(time_duration o) {
    us += o.us;
    return *this;
  }
  time_duration operator*(float f) const { return {int64_t(us * f)}; }
};
using time_point = time_duration;
struct real_time_clock {
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  static time_point now() {
    return {std::chrono::duration_cast<std::chrono::microseconds>(
                std::chrono::steady_clock::now().time_since_epoch())
                .count()};
  }
  void restart() { start = std::chrono::steady_clock::now(); }
  time_duration elapsed() const {
    return {std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() -
                                                                  start)
                .count()};
  }
};
inline std::string human_readable_duration(time_duration d) {
  char b[64];
  snprintf(b, sizeof b, "%.3f s", d.us / 1e6);
  return b;
}
inline std::string human_readable_size(double bytes) {
  char b[64];
  snprintf(b, sizeof b, "%.0f B", bytes);
  return b;
}
inline std::string human_readable_quantity(double q) {
  char b[64];
  snprintf(b, sizeof b, "%.0f", q);
  return b;
}
inline std::string pathname_directory(const std::string& p) {
  auto s = p.find_last_of('/');
  return s == std::string::npos ? std::string() : p.substr(0, s + 1);
}
}  // namespace sl
