// Compile-time checks of the public types (`npm run typecheck:test`; nothing runs).
import {
  S2HClient,
  S2H_CLIENT_DEFAULTS,
  mediapipeLandmarks,
  motionFromPose,
  type FramePolicy,
  type Hand,
  type Quat,
  type RetargetResult,
  type Rig,
  type components,
} from "../src/index.js";

type Equal<A, B> = (<T>() => T extends A ? 1 : 2) extends <T>() => T extends B ? 1 : 2 ? true : false;
const check = <T extends true>(): T => true as T;

// Quaternions are [x, y, z, w] tuples.
const q: Quat = [0, 0, 0, 1];
// @ts-expect-error a quaternion has four components
const bad: Quat = [0, 0, 1];
void bad;

// The narrowed wire types stay assignable to the generated ones (a renamed or removed field fails here).
type Schemas = components["schemas"];
const asGenerated = (r: RetargetResult): Schemas["RetargetResponse"] => r;
const rigAsGenerated = (r: Rig): Schemas["Rig"] => r;
check<Equal<keyof Hand, keyof Schemas["Hand"]>>();
check<Equal<keyof Rig, keyof Schemas["Rig"]>>();
check<Equal<keyof RetargetResult, keyof Schemas["RetargetResponse"]>>();
check<Equal<FramePolicy, "native" | "resample">>();

// Overloads: JSON gives a result, GLB gives bytes.
async function overloads(client: S2HClient): Promise<void> {
  const json: RetargetResult = await client.retarget("a", "b", motionFromPose({ Index_Proximal_L: q }));
  const glb: Uint8Array = await client.retarget("a", "b", motionFromPose({ n: q }), { accept: "glb", mode: "copy" });
  const fromJob: Uint8Array = await client.jobResult("j", { accept: "glb" });
  // Landmarks take the rig's place and the motion's: (landmarks, target, options)
  const hand = mediapipeLandmarks([Array.from({ length: 21 }, (): [number, number, number] => [0, 0, 0]), null], "left");
  const fromLandmarks: RetargetResult = await client.retarget(hand, "b", { mode: "direction_copy" });
  const landmarkGlb: Uint8Array = await client.retarget(hand, "b", { accept: "glb" });
  await client.submitJob(hand, "b", { idempotencyKey: "k" });
  // @ts-expect-error landmarks are the motion: no motion beside them
  await client.retarget(hand, "b", motionFromPose({ n: q }));
  const landmarksAsGenerated = (l: typeof hand): Omit<Schemas["SourceLandmarks"], "smoothing"> => l;
  void [json, glb, fromJob, fromLandmarks, landmarkGlb, landmarksAsGenerated, asGenerated, rigAsGenerated];
}
void overloads;
void S2H_CLIENT_DEFAULTS.baseUrl;
