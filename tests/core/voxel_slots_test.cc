#include "nslslam/core/voxel_slots.h"

#include <gtest/gtest.h>

#include <unordered_map>

namespace nsl {
namespace {

// Slots are dense and in first-insertion order, a key keeps its slot through many table growths,
// and keys that collide in the low bits (the z index alone differs) stay apart.
TEST(VoxelSlots, DenseSlotsInInsertionOrderThroughGrowth) {
  VoxelSlots slots;
  std::unordered_map<uint64_t, uint32_t> reference;
  uint64_t state = 12345;
  for (int i = 0; i < 200000; ++i) {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    const uint64_t key = (state >> 33) % 50000 * (i % 2 == 0 ? 1 : (uint64_t{1} << 42));
    const auto [it, inserted] = reference.emplace(key, static_cast<uint32_t>(reference.size()));
    ASSERT_EQ(slots.Insert(key), it->second) << "insert " << i;
    ASSERT_EQ(slots.Insert(key), it->second) << "the cached last key";
    (void)inserted;
  }
  ASSERT_EQ(slots.size(), reference.size());
  for (const auto& [key, slot] : reference) ASSERT_EQ(slots.keys()[slot], key);
}

}  // namespace
}  // namespace nsl
