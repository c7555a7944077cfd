// Cross-engine: the same drop run by LIGGGHTS 3.8 (Debian package), from a deck we generate,
// in the test itself (issue #3: drop COR within 0.01 of LIGGGHTS).
#include <catch2/catch.hpp>

#include "burdencal/sim/liggghts.h"
#include "helpers.h"

using namespace burdencal;
using namespace burdencal::sim;

TEST_CASE("drop COR agrees with LIGGGHTS within 0.01 (same deck, same time step)",
          "[physics][liggghts]") {
  const nlohmann::json j = {
      {"format", "burdencal.card/1"},
      {"materials",
       {{"pellet", {{"density_kgm3", 3990}, {"youngs_modulus_pa", 5e7}, {"poisson_ratio", 0.24}}},
        {"steel", {{"density_kgm3", 7850}, {"youngs_modulus_pa", 2e11}, {"poisson_ratio", 0.3}}}}},
      {"pairs",
       {{"pellet-pellet",
         {{"restitution", 0.42}, {"static_friction", 0.65}, {"rolling_friction", 0.24}}},
        {"pellet-steel",
         {{"restitution", 0.62}, {"static_friction", 0.36}, {"rolling_friction", 0.1}}}}}};
  const MaterialCard card = MaterialCard::FromJson(j, "card");
  for (const int surface : {0, 1}) {
    ScenarioOptions o;
    o.surface = surface;
    const DropResult ours = SimulateDrop(card, o, 0.3, 1);
    REQUIRE(ours.impacts.size() == 1);
    const auto dir = test::ScratchDir(fmt::format("liggghts-drop-{}", surface));
    WriteLiggghtsDropDeck(card, o, 0.3, ours.dt_s, ours.impacts[0].t_s + 0.02, dir.string());
    const std::string cmd = "cd " + dir.string() + " && liggghts -in in.drop > log.txt 2>&1";
    REQUIRE(std::system(cmd.c_str()) == 0);
    const DropResult lig = ReadLiggghtsDrop(dir.string(), 0.007);
    REQUIRE(lig.impacts.size() >= 1);
    INFO("surface " << surface << ": ours " << ours.impacts[0].cor << ", LIGGGHTS "
                    << lig.impacts[0].cor);
    CHECK(std::abs(ours.impacts[0].cor - lig.impacts[0].cor) <= 0.01);
    CHECK(ours.impacts[0].v_in_mps == Approx(lig.impacts[0].v_in_mps).epsilon(1e-3));
    const double e = surface == 0 ? 0.42 : 0.62;
    CHECK(std::abs(lig.impacts[0].cor - e) <= 0.01);
  }
}
