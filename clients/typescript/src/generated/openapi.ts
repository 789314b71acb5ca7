// Generated from clients/openapi.json by scripts/generate.mjs (openapi-typescript). Do not edit:
// run `npm run generate` in clients/typescript after `make openapi`.

export type paths = {
    "/healthz": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        /**
         * Liveness
         * @description The process is up.
         */
        get: operations["health-healthz"];
        put?: never;
        post?: never;
        delete?: never;
        options?: never;
        head?: never;
        patch?: never;
        trace?: never;
    };
    "/metrics": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        /**
         * Prometheus metrics
         * @description Requests, latency histograms, frames retargeted, pool queue depth and workers (text exposition).
         *
         *     With API keys on it needs a bearer key: ``S2H_METRICS_KEY`` when set, else any tenant's key
         *     (``S2H_METRICS_PUBLIC=true`` opens it).
         */
        get: operations["health-metrics"];
        put?: never;
        post?: never;
        delete?: never;
        options?: never;
        head?: never;
        patch?: never;
        trace?: never;
    };
    "/readyz": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        /**
         * Readiness
         * @description Ready when the model is loaded, the worker pool is warm and the store is reachable.
         */
        get: operations["health-readyz"];
        put?: never;
        post?: never;
        delete?: never;
        options?: never;
        head?: never;
        patch?: never;
        trace?: never;
    };
    "/v1/jobs": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        get?: never;
        put?: never;
        /**
         * Start a retarget job
         * @description Same body as ``POST /v1/retarget``; clips up to ``S2H_JOB_MAX_FRAMES`` frames.
         *
         *     With ``Idempotency-Key``, a retried submission (same key, same body, same tenant) answers the job it
         *     created the first time instead of starting another one, on any replica.
         */
        post: operations["jobs-create_job"];
        delete?: never;
        options?: never;
        head?: never;
        patch?: never;
        trace?: never;
    };
    "/v1/jobs/{job_id}": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        /** Poll a job */
        get: operations["jobs-read_job"];
        put?: never;
        post?: never;
        delete?: never;
        options?: never;
        head?: never;
        patch?: never;
        trace?: never;
    };
    "/v1/jobs/{job_id}/result": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        /**
         * Fetch a job's result
         * @description A succeeded job's result, as JSON (default) or GLB; 409 while queued or running, or if it failed.
         */
        get: operations["jobs-read_job_result"];
        put?: never;
        post?: never;
        delete?: never;
        options?: never;
        head?: never;
        patch?: never;
        trace?: never;
    };
    "/v1/retarget": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        get?: never;
        put?: never;
        /**
         * Retarget a clip (synchronous)
         * @description Retarget the source rig's finger motion onto the target rig.
         *
         *     ``Accept: application/json`` (default) gives node-local rotations (x, y, z, w) for every mapped finger
         *     joint of the target plus scores; ``Accept: model/gltf-binary`` gives the target rig with one animation.
         *     Clips over ``S2H_SYNC_MAX_FRAMES`` frames get 413: POST them to ``/v1/jobs``.
         */
        post: operations["retarget-retarget"];
        delete?: never;
        options?: never;
        head?: never;
        patch?: never;
        trace?: never;
    };
    "/v1/rigs": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        /** List this tenant's rigs */
        get: operations["rigs-list_rigs"];
        put?: never;
        /**
         * Register a rig
         * @description Upload and register a rig: parse, hand mapping, TBS annotation and shape parameters happen once, here.
         *
         *     ``201`` for a new rig, ``200`` when the same bytes are already registered for this tenant (same id).
         */
        post: operations["rigs-create_rig"];
        delete?: never;
        options?: never;
        head?: never;
        patch?: never;
        trace?: never;
    };
    "/v1/rigs/{rig_id}": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        /** Read a rig */
        get: operations["rigs-read_rig"];
        put?: never;
        post?: never;
        /** Delete a rig */
        delete: operations["rigs-delete_rig"];
        options?: never;
        head?: never;
        /**
         * Correct a finger's twist-bend-splay frame
         * @description Rotate a finger's splay/bend axes about its twist axis.
         *
         *     The stored frames, the ETag and later retargets change accordingly.
         */
        patch: operations["rigs-update_rig"];
        trace?: never;
    };
    "/v1/rigs/{rig_id}/file": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        /** Download the original upload */
        get: operations["rigs-read_rig_file"];
        put?: never;
        post?: never;
        delete?: never;
        options?: never;
        head?: never;
        patch?: never;
        trace?: never;
    };
};
export type webhooks = Record<string, never>;
export type components = {
    schemas: {
        /** FingerOverride */
        FingerOverride: {
            /**
             * Splay Rotation Deg
             * @description rotate the finger's splay/bend axes about its twist axis
             */
            splay_rotation_deg: number;
        };
        /**
         * Hand
         * @description One hand as registration found and annotated it.
         */
        Hand: {
            /**
             * Annotation
             * @description how the twist-bend-splay frames were found (mesh ray fan, skeleton fallback or manual)
             * @enum {string}
             */
            annotation: "mesh" | "skeleton" | "override";
            /**
             * Fingers
             * @description per finger the hand has: [proximal, intermediate, distal, tip] node names; tip is null when the rig has no tip joint, a joint null when it is virtual (a chain shortened by a zero-length bone, never rotated)
             */
            fingers: {
                [key: string]: (string | null)[];
            };
            /**
             * Hand Size
             * @description wrist to middle knuckle, rig units
             */
            hand_size: number;
            /**
             * Missing Fingers
             * @description the fingers the hand lacks (a three- or four-digit hand): retargeting onto it drops them, with a warning; from it, the target's stay at rest
             */
            missing_fingers?: ("thumb" | "index" | "middle" | "ring" | "pinky")[];
            /**
             * Overrides
             * @description the PATCH overrides in force, by finger (0° puts a finger back to automatic)
             */
            overrides?: {
                [key: string]: components["schemas"]["FingerOverride"];
            };
            /**
             * Shape
             * @description shape parameters of the hand (the network's static input)
             */
            shape: number[];
            /**
             * Tbs Frames
             * @description per finger 4 rotation matrices (3×3, row lists) whose columns are the twist, bend and splay axes, in the rig's rest world frame
             */
            tbs_frames: {
                [key: string]: number[][][];
            };
            /**
             * Tip Source
             * @description where each fingertip position came from
             */
            tip_source: {
                [key: string]: "joint" | "mesh" | "extrapolated";
            };
            /**
             * Wrist
             * @description wrist node name
             */
            wrist: string;
        };
        /** Hands */
        Hands: {
            left: components["schemas"]["Hand"] | null;
            right: components["schemas"]["Hand"] | null;
        };
        /** Job */
        Job: {
            /** Created At */
            created_at: string;
            /** @description why the job failed */
            error?: components["schemas"]["Problem"] | null;
            /**
             * Frames
             * @description T of the result, once succeeded
             */
            frames?: number | null;
            /** Id */
            id: string;
            /**
             * Result
             * @description where the result is, once succeeded
             */
            result?: string | null;
            /**
             * Status
             * @enum {string}
             */
            status: "queued" | "running" | "succeeded" | "failed";
            /** Updated At */
            updated_at: string;
        };
        /**
         * MotionAnimation
         * @description An animation stored in the source rig's own file, by name or by index.
         */
        MotionAnimation: {
            /**
             * Animation
             * @description animation name, or its index in the file
             */
            animation: string | number;
        };
        /**
         * MotionTracks
         * @description Per-node rotation tracks, sampled uniformly at ``fps``.
         */
        MotionTracks: {
            /**
             * Fps
             * @description frames per second (> 0, at most 1000)
             */
            fps: number;
            /**
             * Rotations
             * @description source node name → T quaternions [x, y, z, w] (scalar last), glTF node-local, one per frame; every node has the same T; nodes not listed stay at their rest rotation
             */
            rotations: {
                [key: string]: number[][];
            };
        };
        /**
         * Problem
         * @description RFC 9457 problem details (``application/problem+json``); extension members may follow.
         */
        Problem: {
            /**
             * Detail
             * @description what exactly is wrong with this request
             */
            detail: string;
            /**
             * Instance
             * @description the request path
             */
            instance?: string | null;
            /**
             * Status
             * @description HTTP status code
             */
            status: number;
            /**
             * Title
             * @description short, fixed summary of the problem type
             */
            title: string;
            /**
             * Type
             * @description problem type URI, ``urn:s2h:problem:<slug>``
             */
            type: string;
        } & {
            [key: string]: unknown;
        };
        /**
         * RetargetRequest
         * @example {
         *       "mode": "asrn",
         *       "motion": {
         *         "fps": 30,
         *         "rotations": {
         *           "Index_Proximal_L": [
         *             [
         *               0,
         *               0,
         *               0.2588,
         *               0.9659
         *             ]
         *           ]
         *         }
         *       },
         *       "source_rig": "<rig id>",
         *       "target_rig": "<rig id>"
         *     }
         */
        RetargetRequest: {
            /**
             * Anatomical Clamp
             * @description mode asrn only: clamp the start's twist/bend/splay angles to the anatomical limits (spec §6.3), widened per frame to wherever the source's own joint goes, and keep the solves inside them: the result never leaves them further than the source does. false: the solves stay inside the limits widened to the start's own angles too (docs/api.md)
             * @default true
             */
            anatomical_clamp: boolean;
            /**
             * Frame Policy
             * @description mode asrn only: run the network on the clip's own frames (native), or resample to the network's 5 fps training rate and slerp back (resample); the result always has the request's frames
             * @default native
             * @enum {string}
             */
            frame_policy: "native" | "resample";
            /**
             * Hands
             * @description source side → target side; default: same side where both rigs have it, a one-hand rig maps to the other rig's single hand (mirrored when the sides differ)
             */
            hands?: {
                [key: string]: "left" | "right";
            } | null;
            /**
             * Keep Contacts
             * @description mode asrn only: refine the frames where the source's fingertips touch (or nearly touch) a fingertip, a phalanx or the palm, so that pinches and rings stay closed and no contact is invented (docs/api.md)
             * @default true
             */
            keep_contacts: boolean;
            /**
             * Mode
             * @description asrn: the network (semantics-preserving); tbs_copy: copy twist-bend-splay angles; copy: copy hand-local rotations; direction_copy: each finger bone points where the source's does in the palm frame (what engines' aligned retargeters give)
             * @default asrn
             * @enum {string}
             */
            mode: "asrn" | "tbs_copy" | "copy" | "direction_copy";
            /**
             * Motion
             * @description the source rig's motion (with source_rig; or send source_landmarks instead)
             */
            motion?: (components["schemas"]["MotionTracks"] | components["schemas"]["MotionAnimation"]) | null;
            /**
             * Semantic Refinement
             * @description mode asrn only: start from the better of the network, TBS Copy and direction copy (by the semantic matrix, per key frame) and move the fingers towards the source's semantic matrix (ASM) directions before the contact refinement. false: the network's output alone is refined, the faster setting (docs/api.md has both measured)
             * @default true
             */
            semantic_refinement: boolean;
            /** @description tracked joint positions of one hand, instead of source_rig + motion (docs/api.md) */
            source_landmarks?: components["schemas"]["SourceLandmarks"] | null;
            /**
             * Source Rig
             * @description id of the rig the motion was made for (with motion; or send source_landmarks instead)
             */
            source_rig?: string | null;
            /**
             * Target Animation
             * @description fix the fingers of an animation stored in the target rig's file (its name, or its index in the file; the rig's animations list them): the motion is laid on its timeline (frame k at k / fps; a shorter motion holds its last frame, a longer one is cut with a warning) and the answer is that animation with the retargeted finger rotations at its key times, every other channel kept as it is (docs/api.md)
             */
            target_animation?: string | number | null;
            /**
             * Target Rig
             * @description id of the rig to retarget onto
             */
            target_rig: string;
        };
        /** RetargetResponse */
        RetargetResponse: {
            /**
             * Fps
             * @description frames per second of the result (the request's rate)
             */
            fps: number;
            /**
             * Frames
             * @description T, the number of frames
             */
            frames: number;
            /**
             * Mode
             * @enum {string}
             */
            mode: "asrn" | "tbs_copy" | "copy" | "direction_copy";
            /**
             * Rotations
             * @description target node name → T quaternions [x, y, z, w], glTF node-local: every mapped finger joint of each retargeted hand
             */
            rotations: {
                [key: string]: number[][];
            };
            /**
             * Scores
             * @description per target side
             */
            scores: {
                [key: string]: components["schemas"]["Scores"];
            };
            /**
             * Times
             * @description with target_animation: the T key times of that animation, seconds, where the frames are (otherwise frame k is at k / fps)
             */
            times?: number[] | null;
            /**
             * Translations
             * @description target node name → T positions [x, y, z], node-local, rig units; only for rigs whose finger joints are not parented along the finger (WebXR-style flat hands)
             */
            translations?: {
                [key: string]: number[][];
            } | null;
            /** Warnings */
            warnings: string[];
        };
        /**
         * Rig
         * @description A registered rig. Registration happens once, at upload; later requests reuse its result.
         */
        Rig: {
            /**
             * Animations
             * @description the animations stored in the file (none: an empty list)
             */
            animations?: components["schemas"]["RigAnimation"][];
            /**
             * Created At
             * @description RFC 3339 UTC timestamp
             */
            created_at: string;
            /**
             * Format
             * @enum {string}
             */
            format: "glb" | "gltf" | "vrm" | "fbx";
            hands: components["schemas"]["Hands"];
            /**
             * Id
             * @description content-derived id (keyed hash of the bytes and the tenant), 64 hex digits
             */
            id: string;
            /** Name */
            name: string;
            /**
             * Warnings
             * @description what registration repaired, guessed or could not use, and the overrides in force
             */
            warnings: string[];
        };
        /**
         * RigAnimation
         * @description One animation stored in the rig file (retarget it with ``"motion": {"animation": name}``).
         */
        RigAnimation: {
            /**
             * Duration S
             * @description seconds, from 0 to its last key
             */
            duration_s: number;
            /**
             * Fps
             * @description the keys' rate when they are evenly spaced, else null
             */
            fps: number | null;
            /**
             * Frames
             * @description key frames of its longest track
             */
            frames: number;
            /**
             * Hands
             * @description the registered hands whose fingers it rotates
             */
            hands: ("left" | "right")[];
            /** Name */
            name: string;
            /**
             * Nodes
             * @description the nodes it animates (rotation, translation, scale or morph target weights)
             */
            nodes: string[];
        };
        /** RigList */
        RigList: {
            /** Count */
            count: number;
            /** Data */
            data: components["schemas"]["Rig"][];
        };
        /**
         * RigPatch
         * @description Manual correction of twist-bend-splay frames, as the paper's annotation tool allows.
         * @example {
         *       "overrides": {
         *         "left": {
         *           "thumb": {
         *             "splay_rotation_deg": 12.5
         *           }
         *         }
         *       }
         *     }
         */
        RigPatch: {
            /** Overrides */
            overrides: {
                [key: string]: {
                    [key: string]: components["schemas"]["FingerOverride"];
                };
            };
        };
        /** Scores */
        Scores: {
            /**
             * Contact F1
             * @description harmonic mean of contact_precision and contact_recall
             */
            contact_f1: number;
            /**
             * Contact Precision
             * @description of the result's skin contacts, the share the source has too (1 when the result has none)
             */
            contact_precision: number;
            /**
             * Contact Recall
             * @description of the source's skin contacts, the share the result keeps (1 when the source has none); pooled over frames and the 19 skin pairs
             */
            contact_recall: number;
            /**
             * Contact Threshold
             * @description σ units (hand size): a skin pair whose joint centres are nearer than this is in contact
             */
            contact_threshold: number;
            /**
             * Contacts
             * @description every skin pair in contact somewhere in the source
             */
            contacts: components["schemas"]["SkinContact"][];
            /**
             * S Finger
             * @description S_finger between source and result (paper §6), as the paper's code counts it: the mean cosine over all 20 x 20 joint pairs, the 20 zero-length diagonal pairs counting 0, so its ceiling is 0.95 (a pose copied onto its own rig)
             */
            s_finger: number;
            /**
             * S Finger Index
             * @description the same for the index finger
             */
            s_finger_index: number | null;
            /**
             * S Finger Middle
             * @description s_finger_offdiag over the rows of the middle finger's joints; null when either hand lacks the finger (the scores then count the fingers both hands have)
             */
            s_finger_middle: number | null;
            /**
             * S Finger Offdiag
             * @description S_finger over the 380 pairs of distinct joints only: -1 to 1, ceiling 1
             */
            s_finger_offdiag: number;
            /**
             * S Finger Pinky
             * @description the same for the pinky
             */
            s_finger_pinky: number | null;
            /**
             * S Finger Ring
             * @description the same for the ring finger
             */
            s_finger_ring: number | null;
            /**
             * S Finger Thumb
             * @description the same for the thumb
             */
            s_finger_thumb: number | null;
            /**
             * S Palm
             * @description S_palm between source and result (paper §6): the mean cosine of the finger-to-palm directions, -1 to 1; 1 = the source's
             */
            s_palm: number;
        };
        /** SkinContact */
        SkinContact: {
            /**
             * Frames
             * @description frames where the source has this contact
             */
            frames: number;
            /**
             * Kept
             * @description share of those frames where the result has the contact too
             */
            kept: number;
            /**
             * Pair
             * @description '<finger>-<finger>' (fingertips), 'thumb-<finger> phalanx' or '<finger>-palm'
             */
            pair: string;
            /**
             * Result
             * @description mean distance over those frames on the result, σ units
             */
            result: number;
            /**
             * Source
             * @description mean distance over those frames on the source, σ units
             */
            source: number;
        };
        /**
         * SourceLandmarks
         * @description Tracked joint positions of one hand (hand tracking instead of a source rig), one frame per entry.
         */
        SourceLandmarks: {
            /**
             * Fps
             * @description frames per second (> 0, at most 1000)
             */
            fps: number;
            /**
             * Layout
             * @description mediapipe-21: MediaPipe Hands' 21 landmarks (0 wrist; 1–4 thumb CMC, MCP, IP, tip; 5–8 index MCP, PIP, DIP, tip; 9–12 middle; 13–16 ring; 17–20 pinky); webxr-25: the 25 joints of WebXR's XRHand in its order (wrist; thumb-metacarpal, -phalanx-proximal, -phalanx-distal, -tip; then index, middle, ring, pinky: -metacarpal, -phalanx-proximal, -phalanx-intermediate, -phalanx-distal, -tip), the positions of the joint poses
             * @enum {string}
             */
            layout: "mediapipe-21" | "webxr-25";
            /**
             * Positions
             * @description T frames, each the layout's points [x, y, z] in its order, or null where tracking was lost (bridged from the neighbouring frames; at most half may be null); any units, any placement: the result is the same for the same hand moved, turned or uniformly scaled
             */
            positions: (number[][] | null)[];
            /**
             * Side
             * @description the hand's anatomical side
             * @enum {string}
             */
            side: "left" | "right";
            /**
             * Smoothing
             * @description filter tracking jitter out of the positions (a bilateral filter in time that keeps changes of pose; docs/geometry.md); false: the frames as sent (clean or synthetic data, or a sequence of unrelated poses one frame each)
             * @default true
             */
            smoothing: boolean;
        };
    };
    responses: never;
    parameters: never;
    requestBodies: never;
    headers: never;
    pathItems: never;
};
export type $defs = Record<string, never>;
export interface operations {
    "health-healthz": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        requestBody?: never;
        responses: {
            /** @description Successful Response */
            200: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": {
                        [key: string]: string;
                    };
                };
            };
        };
    };
    "health-metrics": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        requestBody?: never;
        responses: {
            /** @description Successful Response */
            200: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "text/plain; version=1.0.0; charset=utf-8": string;
                };
            };
            /** @description API keys are on and the bearer key is missing or not valid for /metrics */
            401: {
                headers: {
                    [name: string]: unknown;
                };
                content?: never;
            };
        };
    };
    "health-readyz": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        requestBody?: never;
        responses: {
            /** @description Successful Response */
            200: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": unknown;
                };
            };
            /** @description not ready: the body names the failing checks */
            503: {
                headers: {
                    [name: string]: unknown;
                };
                content?: never;
            };
        };
    };
    "jobs-create_job": {
        parameters: {
            query?: never;
            header?: {
                /** @description retries with the same key and body get the same job; a different body → 422 */
                "idempotency-key"?: string | null;
            };
            path?: never;
            cookie?: never;
        };
        requestBody: {
            content: {
                "application/json": components["schemas"]["RetargetRequest"];
            };
        };
        responses: {
            /** @description Successful Response */
            202: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Job"];
                };
            };
            /** @description Bad Request */
            400: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unauthorized */
            401: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Found */
            404: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Acceptable */
            406: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Request Entity Too Large */
            413: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unsupported Media Type */
            415: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unprocessable Entity */
            422: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Too Many Requests */
            429: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Service Unavailable */
            503: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Gateway Timeout */
            504: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
        };
    };
    "jobs-read_job": {
        parameters: {
            query?: never;
            header?: never;
            path: {
                job_id: string;
            };
            cookie?: never;
        };
        requestBody?: never;
        responses: {
            /** @description Successful Response */
            200: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Job"];
                };
            };
            /** @description Bad Request */
            400: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unauthorized */
            401: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Found */
            404: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Acceptable */
            406: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Request Entity Too Large */
            413: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unsupported Media Type */
            415: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unprocessable Entity */
            422: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Too Many Requests */
            429: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Service Unavailable */
            503: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Gateway Timeout */
            504: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
        };
    };
    "jobs-read_job_result": {
        parameters: {
            query?: never;
            header?: never;
            path: {
                job_id: string;
            };
            cookie?: never;
        };
        requestBody?: never;
        responses: {
            /** @description the retargeted finger rotations (JSON) or the target rig animated with them (GLB) */
            200: {
                headers: {
                    /** @description GLB answers of POST /v1/retarget: per target side, s_palm, s_finger, s_finger_offdiag, contact_precision, contact_recall and contact_f1, as compact JSON */
                    "S2H-Scores"?: string;
                    /** @description GLB answers: the JSON answer's warnings, then what the GLB writer repaired or dropped, a JSON list of strings */
                    "S2H-Warnings"?: string;
                    [name: string]: unknown;
                };
                content: {
                    "application/json": unknown;
                    "model/gltf-binary": string;
                };
            };
            /** @description Bad Request */
            400: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unauthorized */
            401: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Found */
            404: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Acceptable */
            406: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Conflict */
            409: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Request Entity Too Large */
            413: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unsupported Media Type */
            415: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unprocessable Entity */
            422: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Too Many Requests */
            429: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Service Unavailable */
            503: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Gateway Timeout */
            504: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
        };
    };
    "retarget-retarget": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        requestBody: {
            content: {
                "application/json": components["schemas"]["RetargetRequest"];
            };
        };
        responses: {
            /** @description the retargeted finger rotations (JSON) or the target rig animated with them (GLB) */
            200: {
                headers: {
                    /** @description GLB answers of POST /v1/retarget: per target side, s_palm, s_finger, s_finger_offdiag, contact_precision, contact_recall and contact_f1, as compact JSON */
                    "S2H-Scores"?: string;
                    /** @description GLB answers: the JSON answer's warnings, then what the GLB writer repaired or dropped, a JSON list of strings */
                    "S2H-Warnings"?: string;
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["RetargetResponse"];
                    "model/gltf-binary": string;
                };
            };
            /** @description Bad Request */
            400: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unauthorized */
            401: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Found */
            404: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Acceptable */
            406: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Request Entity Too Large */
            413: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unsupported Media Type */
            415: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unprocessable Entity */
            422: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Too Many Requests */
            429: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Service Unavailable */
            503: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Gateway Timeout */
            504: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
        };
    };
    "rigs-list_rigs": {
        parameters: {
            query?: never;
            header?: never;
            path?: never;
            cookie?: never;
        };
        requestBody?: never;
        responses: {
            /** @description Successful Response */
            200: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["RigList"];
                };
            };
            /** @description Bad Request */
            400: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unauthorized */
            401: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Found */
            404: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Conflict */
            409: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Request Entity Too Large */
            413: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unsupported Media Type */
            415: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unprocessable Entity */
            422: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Too Many Requests */
            429: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Service Unavailable */
            503: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
        };
    };
    "rigs-create_rig": {
        parameters: {
            query?: {
                /** @description display name (raw uploads) */
                name?: string | null;
            };
            header?: never;
            path?: never;
            cookie?: never;
        };
        /** @description the rig file: multipart/form-data with a part `file` (and optional field `name`), or the raw bytes (GLB, glTF with embedded data: buffers, VRM 0.x/1.0, FBX) */
        requestBody: {
            content: {
                "application/octet-stream": string;
                "model/gltf-binary": string;
                "model/gltf+json": string;
                "multipart/form-data": {
                    /** Format: binary */
                    file: string;
                    name?: string;
                };
            };
        };
        responses: {
            /** @description the same bytes were already registered */
            200: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Rig"];
                };
            };
            /** @description Successful Response */
            201: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Rig"];
                };
            };
            /** @description Bad Request */
            400: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unauthorized */
            401: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Found */
            404: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Conflict */
            409: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Request Entity Too Large */
            413: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unsupported Media Type */
            415: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unprocessable Entity */
            422: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Too Many Requests */
            429: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Service Unavailable */
            503: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
        };
    };
    "rigs-read_rig": {
        parameters: {
            query?: never;
            header?: {
                "if-none-match"?: string | null;
            };
            path: {
                rig_id: string;
            };
            cookie?: never;
        };
        requestBody?: never;
        responses: {
            /** @description Successful Response */
            200: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Rig"];
                };
            };
            /** @description If-None-Match matched the current ETag */
            304: {
                headers: {
                    [name: string]: unknown;
                };
                content?: never;
            };
            /** @description Bad Request */
            400: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unauthorized */
            401: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Found */
            404: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Conflict */
            409: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Request Entity Too Large */
            413: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unsupported Media Type */
            415: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unprocessable Entity */
            422: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Too Many Requests */
            429: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Service Unavailable */
            503: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
        };
    };
    "rigs-delete_rig": {
        parameters: {
            query?: never;
            header?: never;
            path: {
                rig_id: string;
            };
            cookie?: never;
        };
        requestBody?: never;
        responses: {
            /** @description Successful Response */
            204: {
                headers: {
                    [name: string]: unknown;
                };
                content?: never;
            };
            /** @description Bad Request */
            400: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unauthorized */
            401: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Found */
            404: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Conflict */
            409: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Request Entity Too Large */
            413: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unsupported Media Type */
            415: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unprocessable Entity */
            422: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Too Many Requests */
            429: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Service Unavailable */
            503: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
        };
    };
    "rigs-update_rig": {
        parameters: {
            query?: never;
            header?: {
                "if-match"?: string | null;
            };
            path: {
                rig_id: string;
            };
            cookie?: never;
        };
        requestBody: {
            content: {
                "application/json": components["schemas"]["RigPatch"];
            };
        };
        responses: {
            /** @description Successful Response */
            200: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Rig"];
                };
            };
            /** @description Bad Request */
            400: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unauthorized */
            401: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Found */
            404: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Conflict */
            409: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Precondition Failed */
            412: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Request Entity Too Large */
            413: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unsupported Media Type */
            415: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unprocessable Entity */
            422: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Too Many Requests */
            429: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Service Unavailable */
            503: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
        };
    };
    "rigs-read_rig_file": {
        parameters: {
            query?: never;
            header?: never;
            path: {
                rig_id: string;
            };
            cookie?: never;
        };
        requestBody?: never;
        responses: {
            /** @description the original upload, byte for byte */
            200: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/octet-stream": string;
                    "model/gltf-binary": string;
                    "model/gltf+json": string;
                };
            };
            /** @description Bad Request */
            400: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unauthorized */
            401: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Not Found */
            404: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Conflict */
            409: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Request Entity Too Large */
            413: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unsupported Media Type */
            415: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Unprocessable Entity */
            422: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Too Many Requests */
            429: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
            /** @description Service Unavailable */
            503: {
                headers: {
                    [name: string]: unknown;
                };
                content: {
                    "application/json": components["schemas"]["Problem"];
                    "application/problem+json": unknown;
                };
            };
        };
    };
}
