#pragma once
// Dense slots for voxel keys (voxel_key.h): the first key inserted gets slot 0, the next new one
// slot 1, and so on; the caller keeps its per-voxel data in a vector indexed by slot.
//
// Two levels, for the cache: the voxels are grouped into 4x4x4 blocks; an open-addressing table
// (linear probing, at most half full) finds a block, whose 64 slot entries lie side by side, and
// the last block is remembered. A depth row walks through neighbouring voxels, so most lookups
// end in the remembered block and a cache line that is already loaded. std::unordered_map spent a
// node allocation on every new voxel and a cache miss or two on every lookup (at 1 cm voxels
// about every second pixel of a frame is a voxel of its own), which made the reconstruction the
// run's second stage in time.

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace nsl {

class VoxelSlots {
 public:
  // The slot of `key`, inserting it (as slot size()) when it is new.
  uint32_t Insert(uint64_t key) {
    const uint64_t block = key & ~kLocalBits;
    if (block != last_block_key_ || blocks_.empty()) {
      last_block_key_ = block;
      last_block_ = FindOrAddBlock(block);
    }
    uint32_t& slot = blocks_[last_block_][Local(key)];
    if (slot == kEmpty) {
      slot = static_cast<uint32_t>(keys_.size());
      keys_.push_back(key);
    }
    return slot;
  }
  size_t size() const { return keys_.size(); }
  // keys()[slot] is the key of each slot, in insertion order.
  const std::vector<uint64_t>& keys() const { return keys_; }

 private:
  static constexpr uint32_t kEmpty = 0xffffffffu;
  // The low two bits of each packed cell index (voxel_key.h: x << 42 | y << 21 | z).
  static constexpr uint64_t kLocalBits = (uint64_t{3} << 42) | (uint64_t{3} << 21) | uint64_t{3};
  static size_t Local(uint64_t key) {
    return static_cast<size_t>(((key >> 42) & 3) | (((key >> 21) & 3) << 2) | ((key & 3) << 4));
  }
  // A multiplicative (Fibonacci) hash: the top bits of the product, which depend on every bit of
  // the key (its low bits see only z and the low bits of y).
  size_t Hash(uint64_t key) const {
    return static_cast<size_t>((key * 0x9e3779b97f4a7c15ull) >> shift_);
  }
  uint32_t FindOrAddBlock(uint64_t block) {
    if (2 * (block_keys_.size() + 1) > table_.size()) Grow();
    const size_t mask = table_.size() - 1;
    for (size_t i = Hash(block) & mask;; i = (i + 1) & mask) {
      const uint32_t b = table_[i];
      if (b == kEmpty) {
        table_[i] = static_cast<uint32_t>(block_keys_.size());
        block_keys_.push_back(block);
        std::array<uint32_t, 64> empty;
        empty.fill(kEmpty);
        blocks_.push_back(empty);
        return table_[i];
      }
      if (block_keys_[b] == block) return b;
    }
  }
  void Grow() {
    table_.assign(table_.empty() ? 1024 : 2 * table_.size(), kEmpty);
    shift_ = 64;
    for (size_t n = table_.size(); n > 1; n >>= 1) --shift_;
    const size_t mask = table_.size() - 1;
    for (uint32_t b = 0; b < block_keys_.size(); ++b) {
      size_t i = Hash(block_keys_[b]) & mask;
      while (table_[i] != kEmpty) i = (i + 1) & mask;
      table_[i] = b;
    }
  }

  std::vector<uint32_t> table_;  // block index, or kEmpty
  int shift_ = 64;               // 64 - log2(table_.size())
  std::vector<uint64_t> block_keys_;
  std::vector<std::array<uint32_t, 64>> blocks_;  // each block's slots by Local(key)
  std::vector<uint64_t> keys_;
  uint64_t last_block_key_ = 0;
  uint32_t last_block_ = 0;
};

}  // namespace nsl
