// World::SaveState / LoadState: see world.h. The dynamic state as a flat little-endian byte
// string: a tag, the counts that must match the world it is loaded into, then each array as a
// length and its raw values (doubles, ints and bytes of trivially copyable types; Eigen vectors
// by their coefficients). Derived data (contact constants, kick factors, thread splits,
// scratch) are rebuilt, so a loaded world steps to the same bits as the one saved.
#include <cstring>
#include <string_view>
#include <type_traits>

#include "burdencal/io/error.h"
#include "burdencal/sim/world.h"

namespace burdencal::sim {

namespace {
constexpr char kTag[] = "burdencal-world-state/3";  // 2: histories hold `sliding`, 3: `damping`

class Writer {
 public:
  explicit Writer(std::string head) : out_(std::move(head)) {}
  template <typename T>
  void Put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    out_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  void Put(const Vec3& v) { Put(v.x()), Put(v.y()), Put(v.z()); }
  template <typename T, typename F>
  void PutArray(const std::vector<T>& a, F each) {
    Put(static_cast<uint64_t>(a.size()));
    for (const T& v : a) each(v);
  }
  std::string take() { return std::move(out_); }

 private:
  std::string out_;
};

class Reader {
 public:
  Reader(std::string_view bytes, const std::string& file) : bytes_(bytes), file_(file) {}
  template <typename T>
  T Get() {
    static_assert(std::is_trivially_copyable_v<T>);
    if (at_ + sizeof(T) > bytes_.size()) throw InputError(file_, "world state is truncated");
    T v;
    std::memcpy(&v, bytes_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return v;
  }
  Vec3 GetVec3() {
    const double x = Get<double>(), y = Get<double>(), z = Get<double>();
    return Vec3(x, y, z);
  }
  // The array's length, which must be `expected` (−1: any, below a sanity bound).
  size_t Length(long expected, const char* what) {
    const uint64_t n = Get<uint64_t>();
    if (expected >= 0 && n != static_cast<uint64_t>(expected))
      throw InputError(file_, std::string("world state: ") + what + " count " + std::to_string(n) +
                                  ", this world has " + std::to_string(expected));
    if (n > bytes_.size()) throw InputError(file_, std::string("world state: bad ") + what);
    return n;
  }
  void Tag() {
    const std::string_view tag(kTag);
    if (bytes_.substr(0, tag.size()) != tag)
      throw InputError(file_, "not a burdencal world state (" + std::string(tag) + ")");
    at_ = tag.size();
  }
  bool done() const { return at_ == bytes_.size(); }

 private:
  std::string_view bytes_;
  const std::string& file_;
  size_t at_ = 0;
};
}  // namespace

std::string World::SaveState(std::string head) const {
  Writer w(std::move(head) + kTag);
  w.Put(time_), w.Put(dt_);
  w.Put(static_cast<uint8_t>(dirty_)), w.Put(static_cast<uint8_t>(forces_ready_));
  w.Put(pair_contacts_), w.Put(wall_contacts_);
  w.PutArray(place_, [&](const Place& p) { w.Put(p.x), w.Put(p.r); });
  w.PutArray(motion_, [&](const Motion& m) { w.Put(m.v), w.Put(m.w); });
  w.PutArray(load_, [&](const Load& l) { w.Put(l.f), w.Put(l.t); });
  w.PutArray(x_at_build_, [&](const Vec3& x) { w.Put(x); });
  w.PutArray(clumps_, [&](const Clump& c) {
    w.Put(c.x), w.Put(c.v), w.Put(c.f), w.Put(c.t), w.Put(c.l_body);
    w.Put(c.q.w()), w.Put(c.q.x()), w.Put(c.q.y()), w.Put(c.q.z());
  });
  w.PutArray(walls_, [&](const PlaneWall& p) { w.Put(p.active_until); });
  w.PutArray(pairs_, [&](const PairIndex& p) { w.Put(p); });
  w.PutArray(pair_hist_, [&](const ContactHistory& h) { w.Put(h); });
  w.PutArray(pair_touch_, [&](uint8_t t) { w.Put(t); });
  w.PutArray(wall_hist_, [&](const std::vector<ContactHistory>& v) {
    w.PutArray(v, [&](const ContactHistory& h) { w.Put(h); });
  });
  w.PutArray(wall_touch_,
             [&](const std::vector<uint8_t>& v) { w.PutArray(v, [&](uint8_t t) { w.Put(t); }); });
  w.PutArray(wall_near_,
             [&](const std::vector<int>& v) { w.PutArray(v, [&](int i) { w.Put(i); }); });
  return w.take();
}

void World::LoadState(std::string_view bytes, const std::string& file) {
  // The contact constants and wall slots first: CheckPairs resets the wall histories.
  if (!pairs_checked_) CheckPairs();
  Reader r(bytes, file);
  r.Tag();
  const double time = r.Get<double>(), dt = r.Get<double>();
  if (dt != dt_) throw InputError(file, "world state has another time step");
  const bool dirty = r.Get<uint8_t>(), ready = r.Get<uint8_t>();
  const int pair_contacts = r.Get<int>(), wall_contacts = r.Get<int>();
  const long n = size();
  r.Length(n, "sphere");
  for (Place& p : place_) p.x = r.GetVec3(), p.r = r.Get<double>();
  r.Length(n, "sphere");
  for (Motion& m : motion_) m.v = r.GetVec3(), m.w = r.GetVec3();
  r.Length(n, "sphere");
  for (Load& l : load_) l.f = r.GetVec3(), l.t = r.GetVec3();
  x_at_build_.resize(r.Length(-1, "build position"));
  for (Vec3& x : x_at_build_) x = r.GetVec3();
  r.Length(static_cast<long>(clumps_.size()), "clump");
  for (Clump& c : clumps_) {
    c.x = r.GetVec3(), c.v = r.GetVec3(), c.f = r.GetVec3(), c.t = r.GetVec3();
    c.l_body = r.GetVec3();
    const double qw = r.Get<double>(), qx = r.Get<double>(), qy = r.Get<double>(),
                 qz = r.Get<double>();
    c.q = Eigen::Quaterniond(qw, qx, qy, qz);
  }
  r.Length(static_cast<long>(walls_.size()), "plane");
  for (PlaneWall& p : walls_) p.active_until = r.Get<double>();
  pairs_.resize(r.Length(-1, "pair"));
  for (PairIndex& p : pairs_) {
    p = r.Get<PairIndex>();
    if (p.i < 0 || p.j < 0 || p.i >= n || p.j >= n || p.constants < 0 ||
        p.constants >= static_cast<int>(pair_constants_.size()))
      throw InputError(file, "world state: a pair names a sphere or kind this world lacks");
  }
  r.Length(static_cast<long>(pairs_.size()), "pair history");
  pair_hist_.resize(pairs_.size());
  for (ContactHistory& h : pair_hist_) h = r.Get<ContactHistory>();
  r.Length(static_cast<long>(pairs_.size()), "pair flag");
  pair_touch_.resize(pairs_.size());
  for (uint8_t& t : pair_touch_) t = r.Get<uint8_t>();
  const long slots = static_cast<long>(walls_.size() + funnels_.size());
  r.Length(slots, "wall");
  for (auto& v : wall_hist_) {
    r.Length(n, "wall history");
    for (ContactHistory& h : v) h = r.Get<ContactHistory>();
  }
  r.Length(slots, "wall");
  for (auto& v : wall_touch_) {
    r.Length(n, "wall flag");
    for (uint8_t& t : v) t = r.Get<uint8_t>();
  }
  wall_near_.resize(r.Length(slots, "wall"));
  for (auto& v : wall_near_) {
    v.resize(r.Length(-1, "wall list"));
    for (int& i : v) {
      i = r.Get<int>();
      if (i < 0 || i >= n) throw InputError(file, "world state: a wall list names no sphere");
    }
  }
  if (!r.done()) throw InputError(file, "world state has trailing bytes");
  time_ = time;
  dirty_ = dirty;
  forces_ready_ = ready;
  pair_contacts_ = pair_contacts;
  wall_contacts_ = wall_contacts;
}

}  // namespace burdencal::sim
