/**
 * Wire types. The generated OpenAPI types (./generated/openapi.ts, from clients/openapi.json) are the source;
 * this file narrows the array shapes the schema cannot express (quaternions, vectors, matrices).
 *
 * Conventions: quaternions are `[x, y, z, w]` (scalar last), glTF node-local — exactly what a glTF animation
 * channel or three.js `bone.quaternion.toArray()` holds; they are sent as given (no normalisation). Lengths
 * are in the rig's own units, times in seconds, frame rates in frames per second.
 */
import type { components } from "./generated/openapi.js";

type Schemas = components["schemas"];

/** A unit quaternion `[x, y, z, w]`, scalar last (glTF and three.js order), node-local. */
export type Quat = [x: number, y: number, z: number, w: number];
/** A position `[x, y, z]` in the rig's units. */
export type Vec3 = [x: number, y: number, z: number];
/** A 3×3 matrix as three rows (it acts on column vectors). */
export type Mat3 = [Vec3, Vec3, Vec3];

export type Side = "left" | "right";
export type Finger = "thumb" | "index" | "middle" | "ring" | "pinky";
export type Mode = Schemas["RetargetRequest"]["mode"] & string;
/** How mode asrn handles the frame rate: the clip's own frames, or resampled to the 5 fps training rate. */
export type FramePolicy = NonNullable<Schemas["RetargetRequest"]["frame_policy"]>;
export type JobStatus = Schemas["Job"]["status"];
/** An RFC 9457 problem body; extension members may follow. */
export type Problem = Schemas["Problem"];
export type Scores = Schemas["Scores"];

/** One hand as registration found and annotated it. */
export type Hand = Omit<Schemas["Hand"], "fingers" | "tip_source" | "tbs_frames"> & {
  /** per finger `[proximal, intermediate, distal, tip]` node names; tip is null without a joint */
  fingers: Record<Finger, [string, string, string, string | null]>;
  tip_source: Record<Finger, "joint" | "mesh" | "extrapolated">;
  /** per finger 4 rotation matrices whose columns are the twist, bend and splay axes (rest world frame) */
  tbs_frames: Record<Finger, [Mat3, Mat3, Mat3, Mat3]>;
};

/** A registered rig; `id` is derived from the uploaded bytes (and the tenant). */
export type Rig = Omit<Schemas["Rig"], "hands"> & { hands: { left: Hand | null; right: Hand | null } };

/** Per-node rotation tracks sampled at `fps`; nodes not listed stay at their rest rotation. */
export type MotionTracks = Omit<Schemas["MotionTracks"], "rotations"> & {
  /** source node name → one quaternion `[x, y, z, w]` per frame, every track the same length */
  rotations: Record<string, Quat[]>;
};
/** An animation stored in the source rig's file, by name or index. */
export type MotionAnimation = Schemas["MotionAnimation"];
export type Motion = MotionTracks | MotionAnimation;

/** `"mediapipe-21"` (MediaPipe Hands' 21 landmarks) or `"webxr-25"` (WebXR `XRHand`'s 25 joints). */
export type LandmarkLayout = Schemas["SourceLandmarks"]["layout"];
/**
 * Tracked joint positions of one hand: a source without a rig (`source_landmarks` on the wire), any units and
 * placement. `mediapipe-21`: 0 wrist, 1–4 thumb CMC…tip, 5–8 index MCP…tip, 9–12 middle, 13–16 ring, 17–20
 * pinky; `webxr-25`: the XRHand joints in their order (the positions of the joint poses).
 */
export type Landmarks = Omit<Schemas["SourceLandmarks"], "positions" | "smoothing"> & {
  /** T frames, each the layout's points `[x, y, z]` in its order, or null where tracking was lost */
  positions: Array<Vec3[] | null>;
  /** filter tracking jitter (the service's default: true); false sends the frames as they are */
  smoothing?: boolean;
};

/** MediaPipe Hands landmarks: T frames of 21 points `[x, y, z]` (null for a frame without the hand). */
export function mediapipeLandmarks(frames: ReadonlyArray<Vec3[] | null>, side: Side, fps = 30): Landmarks {
  return { layout: "mediapipe-21", side, fps, positions: [...frames] };
}

/** WebXR hand joints: T frames of the 25 `XRHand` joint positions in its order (`XRJointPose.transform.position`). */
export function webxrLandmarks(frames: ReadonlyArray<Vec3[] | null>, side: Side, fps = 72): Landmarks {
  return { layout: "webxr-25", side, fps, positions: [...frames] };
}

/** Whether a retarget source is tracked landmarks (rather than a rig). */
export function isLandmarks(source: unknown): source is Landmarks {
  return typeof source === "object" && source !== null && "layout" in source && "positions" in source;
}

/** The retargeted finger motion of the target rig. */
export type RetargetResult = Omit<Schemas["RetargetResponse"], "rotations" | "translations" | "scores"> & {
  /** target node name → one quaternion `[x, y, z, w]` per frame (every mapped finger joint) */
  rotations: Record<string, Quat[]>;
  /** node-local positions, only for flat (WebXR-style) hands */
  translations?: Record<string, Vec3[]> | null;
  /** per target side */
  scores: Partial<Record<Side, Scores>>;
};

export type Job = Schemas["Job"];

/** `PATCH /v1/rigs/{id}`: degrees to rotate a finger's splay/bend axes about its twist axis. */
export type RigOverrides = Partial<Record<Side, Partial<Record<Finger, number | { splay_rotation_deg: number }>>>>;

/** A one-frame clip from a static pose (node name → quaternion `[x, y, z, w]`). */
export function motionFromPose(pose: Record<string, Quat>, fps = 30): MotionTracks {
  return motionFromPoses([pose], fps);
}

/** A clip with one frame per pose; the nodes are those of the first pose. */
export function motionFromPoses(poses: ReadonlyArray<Record<string, Quat>>, fps = 30): MotionTracks {
  const rotations: Record<string, Quat[]> = {};
  const first = poses[0] ?? {};
  for (const name of Object.keys(first)) {
    rotations[name] = poses.map((pose, t) => {
      const q = pose[name];
      if (q === undefined) throw new TypeError(`pose ${t} has no rotation for node ${JSON.stringify(name)}`);
      return q;
    });
  }
  return { fps, rotations };
}
