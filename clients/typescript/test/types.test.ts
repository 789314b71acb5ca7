// Compile-time checks of the public types (`npm run typecheck:test`; nothing runs).
import {
  S2HClient,
  S2H_CLIENT_DEFAULTS,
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
  void [json, glb, fromJob, asGenerated, rigAsGenerated];
}
void overloads;
void S2H_CLIENT_DEFAULTS.baseUrl;
