// Physical constants shared by measurement and the virtual lab (SI).
#pragma once

namespace burdencal {
constexpr double kStandardGravity = 9.80665;  // m/s² (CGPM 1901); lab g differs by < 0.3 %
constexpr double kPi = 3.14159265358979323846;
constexpr double kDegPerRad = 180.0 / kPi;
}  // namespace burdencal
