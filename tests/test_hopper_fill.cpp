#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "engine.hpp"
#include "scene/hopper_fill.hpp"

namespace {

constexpr double kR = 0.005;  // m, the paper's mean radius
constexpr double kDeg = M_PI / 180.0;

hf::ConeWall paper_cone(double alpha_deg = 60, double height = 0.7) {
  hf::ConeWall c;
  c.alpha = alpha_deg * kDeg;
  c.orifice = 8 * kR;
  c.height = height;
  return c;
}

void expect_valid(const hf::ConeWall& cone, const std::vector<hf::Vec3>& s, double spacing,
                  double clearance) {
  const double z_o = 0.5 * cone.orifice * std::tan(cone.alpha);
  for (std::size_t a = 0; a < s.size(); ++a) {
    const hf::Vec3 x = s[a];
    const double rr = std::hypot(x.x, x.y);
    ASSERT_LT(rr, x.z / std::tan(cone.alpha)) << "site " << a << " outside the cone";
    ASSERT_GE(hf::cone_gap(cone, x).d, clearance) << "site " << a << " too close to the wall";
    ASSERT_GE(x.z, z_o + clearance) << "site " << a << " too close to the orifice plane";
    ASSERT_LE(x.z, z_o + cone.height - clearance) << "site " << a << " above the cone top";
  }
  // No two sites closer than the spacing (tiny slack for rounding of i * spacing).
  for (std::size_t a = 0; a < s.size(); ++a)
    for (std::size_t b = a + 1; b < s.size(); ++b)
      ASSERT_GE(hf::norm(s[b] - s[a]), spacing * (1 - 1e-12)) << "sites " << a << ", " << b;
}

}  // namespace

TEST(HopperFill, SitesInsideConeClearOfWallAndOrifice) {
  const hf::ConeWall cone = paper_cone(60, 0.3);
  const double spacing = 3 * kR, clearance = 1.05 * kR;
  const auto s = hf::cone_lattice(cone, spacing, clearance, 2000);
  ASSERT_EQ(s.size(), 2000u);
  expect_valid(cone, s, spacing, clearance);
}

TEST(HopperFill, OtherAnglesAndSpacing) {
  for (double alpha : {45.0, 75.0}) {
    const hf::ConeWall cone = paper_cone(alpha, 0.3);
    const double spacing = 4 * kR, clearance = 1.05 * kR;
    const auto s = hf::cone_lattice(cone, spacing, clearance, 300);
    ASSERT_EQ(s.size(), 300u);
    expect_valid(cone, s, spacing, clearance);
  }
}

TEST(HopperFill, CountHonouredBottomUpAndDeterministic) {
  const hf::ConeWall cone = paper_cone();
  for (std::size_t n : {std::size_t{0}, std::size_t{1}, std::size_t{37}, std::size_t{20000}}) {
    const auto s = hf::cone_lattice(cone, 3 * kR, 1.05 * kR, n);
    EXPECT_EQ(s.size(), n);
    for (std::size_t k = 1; k < s.size(); ++k) EXPECT_LE(s[k - 1].z, s[k].z);  // layer order
    EXPECT_EQ(s, hf::cone_lattice(cone, 3 * kR, 1.05 * kR, n));
  }
  // A prefix of a longer fill is the shorter fill.
  const auto a = hf::cone_lattice(cone, 3 * kR, 1.05 * kR, 500);
  const auto b = hf::cone_lattice(cone, 3 * kR, 1.05 * kR, 800);
  EXPECT_TRUE(std::equal(a.begin(), a.end(), b.begin()));
  // Lattice sites: integer multiples of the spacing across, one column on the axis.
  EXPECT_EQ(a[0].x, 0.0);
  EXPECT_EQ(a[0].y, 0.0);
}

TEST(HopperFill, LatticeThatDoesNotFitThrows) {
  const hf::ConeWall cone = paper_cone(60, 0.1);
  try {
    hf::cone_lattice(cone, 3 * kR, 1.05 * kR, 20000);
    FAIL() << "expected GeometryError";
  } catch (const hf::GeometryError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("the lattice does not fit"), std::string::npos) << m;
    EXPECT_NE(m.find("20000 grains requested"), std::string::npos) << m;
    EXPECT_NE(m.find("raise hopper.height"), std::string::npos) << m;
  }
  // Exactly the capacity fits; one more does not.
  std::size_t cap = 0;
  try {
    hf::cone_lattice(cone, 3 * kR, 1.05 * kR, 1000000);
  } catch (const hf::GeometryError& e) {
    cap =
        std::stoul(std::string(e.what()).substr(std::string("the lattice does not fit: ").size()));
  }
  ASSERT_GT(cap, 0u);
  EXPECT_EQ(hf::cone_lattice(cone, 3 * kR, 1.05 * kR, cap).size(), cap);
  EXPECT_THROW(hf::cone_lattice(cone, 3 * kR, 1.05 * kR, cap + 1), hf::GeometryError);
}

TEST(HopperFill, BadGeometryThrows) {
  for (double alpha : {0.0, 90.0, -10.0, 120.0, std::nan("")}) {
    try {
      hf::cone_lattice(paper_cone(alpha), 3 * kR, kR, 10);
      FAIL() << "alpha " << alpha << " accepted";
    } catch (const hf::GeometryError& e) {
      EXPECT_NE(std::string(e.what()).find("alpha"), std::string::npos) << e.what();
    }
  }
  hf::ConeWall c = paper_cone();
  c.orifice = 0;
  EXPECT_THROW(hf::cone_lattice(c, 3 * kR, kR, 10), hf::GeometryError);
  c = paper_cone();
  c.height = -1;
  EXPECT_THROW(hf::cone_lattice(c, 3 * kR, kR, 10), hf::GeometryError);
  try {
    hf::cone_lattice(paper_cone(), 1.5 * kR, kR, 10);  // spacing < 2 clearance
    FAIL() << "spacing < 2 clearance accepted";
  } catch (const hf::GeometryError& e) {
    EXPECT_NE(std::string(e.what()).find("spacing"), std::string::npos) << e.what();
  }
}

TEST(HopperFill, AddGrainsRadiiVelocitiesIdsSeeded) {
  const hf::ConeWall cone = paper_cone();
  const auto s = hf::cone_lattice(cone, 3 * kR, 1.05 * kR, 3000);
  hf::Engine a, b, c;
  hf::add_hopper_grains(a, s, kR, 0.05, 8000, 0.1, 42, 0);
  hf::add_hopper_grains(b, s, kR, 0.05, 8000, 0.1, 42, 0);
  hf::add_hopper_grains(c, s, kR, 0.05, 8000, 0.1, 43, 0);
  ASSERT_EQ(a.particles.size(), s.size());
  double rmin = 1, rmax = 0;
  for (std::size_t k = 0; k < s.size(); ++k) {
    EXPECT_EQ(a.particles.id[k], k);
    EXPECT_EQ(a.particles.pos[k], s[k]);
    rmin = std::min(rmin, a.particles.radius[k]);
    rmax = std::max(rmax, a.particles.radius[k]);
    const hf::Vec3 v = a.particles.vel[k];
    EXPECT_LE(std::max({std::abs(v.x), std::abs(v.y), std::abs(v.z)}), 0.1);
    EXPECT_EQ(a.particles.radius[k], b.particles.radius[k]);
    EXPECT_EQ(a.particles.vel[k], b.particles.vel[k]);
  }
  EXPECT_GE(rmin, 0.95 * kR);
  EXPECT_LE(rmax, 1.05 * kR);
  EXPECT_LT(rmin, 0.951 * kR);  // the spread is used
  EXPECT_GT(rmax, 1.049 * kR);
  EXPECT_NE(a.particles.radius, c.particles.radius);
  EXPECT_THROW(hf::add_hopper_grains(a, s, kR, 1.5, 8000, 0.1, 1, 0), std::invalid_argument);
}
