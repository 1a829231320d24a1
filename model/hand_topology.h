#pragma once
// The fixed anatomy of the hand skeleton (Yang et al. 2020, Fig. 4): 16 parts,
// 16 joints, 5 fingertip key points and 20 bones. Right hand; left hands are
// mirrored before they enter the model.
//
// Joints: wrist (root, centre of the wrist plane), palm (centre of the palm),
// and per digit the joints between its segments. The thumb's carpometacarpal
// motion is carried by the palm -> thumb MCP bone. Bones run parent joint ->
// child joint, or -> fingertip key point for distal segments.
#include <array>
#include <string_view>

namespace hs::model {

constexpr int kNumParts = 16;
constexpr int kNumJoints = 16;
constexpr int kNumFingertips = 5;
constexpr int kNumBones = 20;
constexpr int kNumDigits = 5;  // thumb, index, middle, ring, little

enum Part : int {
  kPalm = 0,
  kThumbMetacarpal, kThumbProximal, kThumbDistal,
  kIndexProximal, kIndexMiddle, kIndexDistal,
  kMiddleProximal, kMiddleMiddle, kMiddleDistal,
  kRingProximal, kRingMiddle, kRingDistal,
  kLittleProximal, kLittleMiddle, kLittleDistal,
};

enum Joint : int {
  kWrist = 0, kPalmCentre,
  kThumbMcp, kThumbIp,
  kIndexMcp, kIndexPip, kIndexDip,
  kMiddleMcp, kMiddlePip, kMiddleDip,
  kRingMcp, kRingPip, kRingDip,
  kLittleMcp, kLittlePip, kLittleDip,
};

constexpr std::array<std::string_view, kNumParts> kPartNames = {
    "palm",
    "thumb_metacarpal", "thumb_proximal", "thumb_distal",
    "index_proximal", "index_middle", "index_distal",
    "middle_proximal", "middle_middle", "middle_distal",
    "ring_proximal", "ring_middle", "ring_distal",
    "little_proximal", "little_middle", "little_distal"};

constexpr std::array<std::string_view, kNumJoints> kJointNames = {
    "wrist", "palm",
    "thumb_mcp", "thumb_ip",
    "index_mcp", "index_pip", "index_dip",
    "middle_mcp", "middle_pip", "middle_dip",
    "ring_mcp", "ring_pip", "ring_dip",
    "little_mcp", "little_pip", "little_dip"};

constexpr std::array<std::string_view, kNumFingertips> kFingertipNames = {
    "thumb_tip", "index_tip", "middle_tip", "ring_tip", "little_tip"};

// The digit a part belongs to: 0 thumb .. 4 little, -1 for the palm.
constexpr int DigitOfPart(int part) { return part == kPalm ? -1 : (part - 1) / 3; }

// A bone's end is a joint (0..15) or a fingertip key point (16 + digit).
constexpr int kFingertipPoint = kNumJoints;

struct Bone {
  int parent_bone;  // -1 for the root bone
  int from;         // joint index
  int to;           // joint index, or kFingertipPoint + digit
  int part;         // the part the bone moves (kPalm for palm bones)
};

// Hierarchy order: every bone comes after its parent.
constexpr std::array<Bone, kNumBones> kBones = {{
    {-1, kWrist, kPalmCentre, kPalm},                          // 0  wrist -> palm
    {0, kPalmCentre, kThumbMcp, kThumbMetacarpal},              // 1  thumb metacarpal
    {1, kThumbMcp, kThumbIp, kThumbProximal},                   // 2
    {2, kThumbIp, kFingertipPoint + 0, kThumbDistal},           // 3
    {0, kPalmCentre, kIndexMcp, kPalm},                         // 4  index metacarpal
    {4, kIndexMcp, kIndexPip, kIndexProximal},                  // 5
    {5, kIndexPip, kIndexDip, kIndexMiddle},                    // 6
    {6, kIndexDip, kFingertipPoint + 1, kIndexDistal},          // 7
    {0, kPalmCentre, kMiddleMcp, kPalm},                        // 8
    {8, kMiddleMcp, kMiddlePip, kMiddleProximal},               // 9
    {9, kMiddlePip, kMiddleDip, kMiddleMiddle},                 // 10
    {10, kMiddleDip, kFingertipPoint + 2, kMiddleDistal},       // 11
    {0, kPalmCentre, kRingMcp, kPalm},                          // 12
    {12, kRingMcp, kRingPip, kRingProximal},                    // 13
    {13, kRingPip, kRingDip, kRingMiddle},                      // 14
    {14, kRingDip, kFingertipPoint + 3, kRingDistal},           // 15
    {0, kPalmCentre, kLittleMcp, kPalm},                        // 16
    {16, kLittleMcp, kLittlePip, kLittleProximal},              // 17
    {17, kLittlePip, kLittleDip, kLittleMiddle},                // 18
    {18, kLittleDip, kFingertipPoint + 4, kLittleDistal},       // 19
}};

}  // namespace hs::model
