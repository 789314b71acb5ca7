/**
 * @s2h/client — TypeScript client for the s2h hand-retargeting service.
 *
 * Quaternions are {@link Quat} `[x, y, z, w]` (scalar last), glTF node-local: what a glTF animation channel or
 * three.js `bone.quaternion.toArray()` holds.
 */
export { S2HClient, S2H_CLIENT_DEFAULTS } from "./client.js";
export type { Accept, JobRef, RetargetOptions, RigRef, S2HClientOptions, WaitJobOptions } from "./client.js";
export {
  BadRequest,
  Conflict,
  JobFailed,
  JobTimeout,
  NotFound,
  Overloaded,
  PayloadTooLarge,
  S2HError,
  ServerError,
  Unauthorized,
  Unprocessable,
  parseRetryAfter,
} from "./errors.js";
export { LiveStream, StreamClosed } from "./stream.js";
export type { StreamAnswer, StreamFrame, StreamOptions, StreamSource, WebSocketConstructor, WebSocketLike } from "./stream.js";
export { isLandmarks, mediapipeLandmarks, motionFromPose, motionFromPoses, webxrLandmarks } from "./types.js";
export type {
  Finger,
  FramePolicy,
  Hand,
  Job,
  JobStatus,
  LandmarkLayout,
  Landmarks,
  Mat3,
  Mode,
  Motion,
  MotionAnimation,
  MotionTracks,
  Problem,
  Quat,
  RetargetResult,
  Rig,
  RigOverrides,
  Scores,
  Side,
  Vec3,
} from "./types.js";
export type { components, paths } from "./generated/openapi.js";
