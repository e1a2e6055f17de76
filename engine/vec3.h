// Vec3: a plain 3-vector for the engine's hot loops, of doubles (Vec3, the
// state and every default path) or of floats (Vec3f, the arithmetic of the
// mixed-precision contact law, numerics.precision = "mixed").
//
// Why not Eigen::Vector3d: 24-byte fixed vectors are not vectorised by Eigen
// anyway, and a POD with inline operators keeps -O0 test builds fast and the
// hot loops easy to read. Eigen is used where linear algebra is real (fits).
// Scalars in the operators are non-deduced (std::type_identity_t), so `2 * v`
// and `0.5 * vf` take the vector's own type.
#ifndef DRUM_ENGINE_VEC3_H_
#define DRUM_ENGINE_VEC3_H_

#include <cmath>
#include <type_traits>

namespace drum::engine {

template <class T>
struct BasicVec3 {
  T x = 0, y = 0, z = 0;
};

using Vec3 = BasicVec3<double>;
using Vec3f = BasicVec3<float>;

template <class T>
inline BasicVec3<T> operator+(BasicVec3<T> a, BasicVec3<T> b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
template <class T>
inline BasicVec3<T> operator-(BasicVec3<T> a, BasicVec3<T> b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
template <class T>
inline BasicVec3<T> operator-(BasicVec3<T> a) {
  return {-a.x, -a.y, -a.z};
}
template <class T>
inline BasicVec3<T> operator*(std::type_identity_t<T> s, BasicVec3<T> a) {
  return {s * a.x, s * a.y, s * a.z};
}
template <class T>
inline BasicVec3<T> operator*(BasicVec3<T> a, std::type_identity_t<T> s) {
  return {s * a.x, s * a.y, s * a.z};
}
template <class T>
inline BasicVec3<T>& operator+=(BasicVec3<T>& a, BasicVec3<T> b) {
  a.x += b.x;
  a.y += b.y;
  a.z += b.z;
  return a;
}
template <class T>
inline BasicVec3<T>& operator-=(BasicVec3<T>& a, BasicVec3<T> b) {
  a.x -= b.x;
  a.y -= b.y;
  a.z -= b.z;
  return a;
}
template <class T>
inline BasicVec3<T>& operator*=(BasicVec3<T>& a, std::type_identity_t<T> s) {
  a.x *= s;
  a.y *= s;
  a.z *= s;
  return a;
}
template <class T>
inline T Dot(BasicVec3<T> a, BasicVec3<T> b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
template <class T>
inline BasicVec3<T> Cross(BasicVec3<T> a, BasicVec3<T> b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <class T>
inline T Norm2(BasicVec3<T> a) {
  return Dot(a, a);
}
template <class T>
inline T Norm(BasicVec3<T> a) {
  return std::sqrt(Dot(a, a));
}

}  // namespace drum::engine

#endif  // DRUM_ENGINE_VEC3_H_
