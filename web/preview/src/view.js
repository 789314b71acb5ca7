// One 3D viewport: a GLB from the service (a rig with one animation), its hand joints marked with spheres,
// the camera framing one hand. Playback time is set from outside so that two views play in sync.

import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { RoomEnvironment } from 'three/addons/environments/RoomEnvironment.js';
import { gltfJson } from './motion.js';

export const FINGERS = ['thumb', 'index', 'middle', 'ring', 'pinky'];
const NEUTRAL = new THREE.Color(0xe8ecf4);
// One uniform material for every mesh ("clay"): poses compare best without textures, and converted rigs
// often arrive with black or missing base colours.
const CLAY = new THREE.MeshStandardMaterial({ color: 0xd9d3c7, roughness: 0.75, metalness: 0 });

/** Wrist + 5 × [proximal, intermediate, distal, tip] node names of a registered hand (21, tips may be null). */
export function handNodes(hand) {
  return [hand.wrist, ...FINGERS.flatMap((f) => hand.fingers[f] ?? [null, null, null, null])];
}


/** The view of a palm from its front: `up` wrist → middle knuckle, `dir` from the palm towards the camera. */
function palmView(wrist, index, middle, pinky, side) {
  const up = new THREE.Vector3().subVectors(middle, wrist).normalize();
  const across = new THREE.Vector3().subVectors(index, pinky).normalize();
  const normal = new THREE.Vector3().crossVectors(up, across).normalize();
  if (side === 'left') normal.negate();
  return { up, dir: normal.multiplyScalar(-1).addScaledVector(across, 0.35).normalize() };
}

export class View {
  constructor(container) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.outputColorSpace = THREE.SRGBColorSpace;
    this.renderer.toneMapping = THREE.ACESFilmicToneMapping;
    container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x2a2f3a);
    // an environment, so that metallic materials (common in converted FBX rigs) do not render black
    const pmrem = new THREE.PMREMGenerator(this.renderer);
    this.scene.environment = pmrem.fromScene(new RoomEnvironment(), 0.04).texture;
    pmrem.dispose();
    this.scene.environmentIntensity = 0.45;
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x445066, 1.2));
    this.key = new THREE.DirectionalLight(0xffffff, 1.5);
    this.scene.add(this.key);
    this.scene.add(this.key.target);
    this.camera = new THREE.PerspectiveCamera(35, 4 / 3, 0.001, 1000);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = false;
    this.controls.addEventListener('change', () => (this.dirty = true));
    this.markers = new THREE.Group();
    this.markers.renderOrder = 10;
    this.scene.add(this.markers);
    this.model = null;
    this.mixer = null;
    this.duration = 0;
    this.clay = true;
    this.dirty = true;
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
  }

  resize() {
    const w = Math.max(1, this.container.clientWidth);
    const h = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.dirty = true;
  }

  clear() {
    if (this.model) {
      this.scene.remove(this.model);
      this.model.traverse((o) => {
        o.geometry?.dispose?.();
        const mats = Array.isArray(o.material) ? o.material : o.material ? [o.material] : [];
        mats.forEach((m) => m.dispose());
      });
    }
    this.markers.clear();
    this.clearPoints();
    this.model = null;
    this.mixer = null;
    this.held = null;
    this.duration = 0;
    this.hands = new Map();
    this.dirty = true;
  }

  /**
   * Show a GLB. `hands`: Map side → 21 node names (handNodes). Node names are resolved through the GLB's own
   * node list (the service keeps node i of the rig as node i), so three.js's name sanitising does not matter.
   */
  async load(buffer, hands) {
    const gltf = await new GLTFLoader().parseAsync(buffer, '');
    this.clear();
    const json = gltfJson(buffer);
    const byIndex = new Map();
    gltf.scene.traverse((o) => {
      const assoc = gltf.parser.associations.get(o);
      if (assoc && assoc.nodes !== undefined && !byIndex.has(assoc.nodes)) byIndex.set(assoc.nodes, o);
    });
    const byName = new Map();
    (json?.nodes ?? []).forEach((n, i) => {
      if (typeof n.name === 'string' && !byName.has(n.name)) byName.set(n.name, i);
    });
    const resolve = (name) => {
      if (!name) return null;
      const i = byName.get(name);
      if (i !== undefined && byIndex.has(i)) return byIndex.get(i);
      return gltf.scene.getObjectByName(THREE.PropertyBinding.sanitizeNodeName(name)) ?? null;
    };
    this.resolve = resolve;
    this.model = gltf.scene;
    this.scene.add(this.model);
    this.model.traverse((o) => {
      if (!o.isMesh) return;
      o.frustumCulled = false; // skinned bounds are the rest pose's
      o.userData.material = o.material;
    });
    this.setClay(this.clay);
    if (gltf.animations.length) {
      this.mixer = new THREE.AnimationMixer(this.model);
      const action = this.mixer.clipAction(gltf.animations[0]);
      action.play();
      this.duration = gltf.animations[0].duration;
    }
    this.hands = new Map();
    for (const [side, names] of hands) {
      const joints = names.map(resolve);
      this.hands.set(side, joints);
    }
    this.setTime(0);
    this.buildMarkers();
    return this;
  }

  /** Show every mesh in the uniform clay material (true) or in the file's own materials (false). */
  setClay(on) {
    this.clay = on;
    this.model?.traverse((o) => {
      if (o.isMesh) o.material = on ? CLAY : o.userData.material;
    });
    this.dirty = true;
  }

  buildMarkers() {
    this.markers.clear();
    const geometry = new THREE.SphereGeometry(1, 14, 10);
    for (const [side, joints] of this.hands) {
      const size = this.handSize(side);
      joints.forEach((joint, j) => {
        if (!joint) return;
        const m = new THREE.Mesh(
          geometry,
          new THREE.MeshBasicMaterial({
            color: NEUTRAL,
            depthTest: false,
            transparent: true,
            opacity: 0.92,
            toneMapped: false,
          }),
        );
        m.renderOrder = 10;
        m.scale.setScalar(size * (j === 0 ? 0.06 : 0.04));
        m.userData = { side, j, joint };
        this.markers.add(m);
      });
    }
    this.updateMarkers();
  }

  /** World positions (Vector3 | null) of a hand's 21 joints at the current time. */
  positions(side) {
    return (this.hands.get(side) ?? []).map((o) => (o ? o.getWorldPosition(new THREE.Vector3()) : null));
  }

  handSize(side) {
    const p = this.positions(side);
    const wrist = p[0];
    const middle = p[1 + 4 * FINGERS.indexOf('middle')];
    return wrist && middle ? Math.max(wrist.distanceTo(middle), 1e-6) : 0.1;
  }

  /** Pose at `t` seconds: looped over the animation, or with `hold` its last frame held past the end. */
  setTime(t, hold = false) {
    if (this.mixer) {
      this.mixer.setTime(this.duration > 0 ? (hold ? Math.min(t, this.duration) : t % this.duration) : 0);
    }
    this.model?.updateMatrixWorld(true);
    this.dirty = true;
  }

  updateMarkers(colours) {
    for (const m of this.markers.children) {
      m.userData.joint.getWorldPosition(m.position);
      const c = colours?.get(m.userData.side)?.[m.userData.j];
      m.material.color.copy(c ?? NEUTRAL);
    }
    this.dirty = true;
  }

  /** Put the camera in front of a hand's palm, fingers pointing up, the whole hand in view. */
  frame(side) {
    const p = this.positions(side);
    const pts = p.filter(Boolean);
    if (!pts.length) return;
    const box = new THREE.Box3().setFromPoints(pts);
    const centre = box.getCenter(new THREE.Vector3());
    const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, this.handSize(side) * 0.9);
    const at = (f, j) => p[1 + 4 * FINGERS.indexOf(f) + j];
    const wrist = p[0];
    const palm = wrist && at('middle', 0) && at('index', 0) && at('pinky', 0);
    const { up, dir } = palm
      ? palmView(wrist, at('index', 0), at('middle', 0), at('pinky', 0), side)
      : { up: new THREE.Vector3(0, 1, 0), dir: new THREE.Vector3(0, 0, 1) };
    const distance = this.aim(centre, radius * 1.05, up, dir);
    this.key.position.copy(this.camera.position).addScaledVector(up, distance * 0.5);
    this.key.target.position.copy(centre);
    this.dirty = true;
  }

  // -- live (/v1/stream) ---------------------------------------------------------------------------------
  /** Stop (true) or resume (false) the GLB's own animation, so that {@link pose} sets the nodes. */
  holdAnimation(on) {
    if (on && this.mixer) {
      this.held = this.mixer;
      this.mixer = null;
    } else if (!on && this.held) {
      this.mixer = this.held;
      this.held = null;
    }
  }

  /** Set node rotations `{name: [x, y, z, w]}` (glTF node-local) and translations `{name: [x, y, z]}`. */
  pose(rotations, translations = {}) {
    for (const [name, q] of Object.entries(rotations ?? {})) this.resolve?.(name)?.quaternion.fromArray(q);
    for (const [name, p] of Object.entries(translations ?? {})) this.resolve?.(name)?.position.fromArray(p);
    this.model?.updateMatrixWorld(true);
    this.updateMarkers();
  }

  clearPoints() {
    if (!this.points) return;
    this.scene.remove(this.points);
    this.points.traverse((o) => o.geometry?.dispose?.());
    this.points = null;
  }

  /**
   * Show tracked landmarks as a skeleton (no model): `points` [[x, y, z] × P], `chains` lists of point indices
   * joined by bones; `palm` the indices of the wrist and the index, middle and pinky knuckles. The camera
   * frames the first call's points, in front of the palm as {@link frame} does.
   */
  showPoints(points, chains, palm, side) {
    const fresh = !this.points;
    if (fresh) {
      this.clear();
      this.points = new THREE.Group();
      const span = new THREE.Box3().setFromPoints(points.map((p) => new THREE.Vector3(...p)));
      const size = Math.max(span.getSize(new THREE.Vector3()).length(), 1e-6);
      const sphere = new THREE.SphereGeometry(size * 0.02, 12, 8);
      const material = new THREE.MeshBasicMaterial({ color: NEUTRAL, toneMapped: false });
      points.forEach(() => this.points.add(new THREE.Mesh(sphere, material)));
      const pairs = chains.flatMap((c) => c.slice(1).map((j, i) => [c[i], j]));
      const bones = new THREE.BufferGeometry();
      bones.setAttribute('position', new THREE.Float32BufferAttribute(new Float32Array(pairs.length * 6), 3));
      const lines = new THREE.LineSegments(bones, new THREE.LineBasicMaterial({ color: 0x8fb3ff }));
      lines.userData.pairs = pairs;
      this.points.add(lines);
      this.points.userData = { lines, count: points.length };
      this.scene.add(this.points);
    }
    const { lines, count } = this.points.userData;
    for (let i = 0; i < count; i += 1) this.points.children[i].position.fromArray(points[i]);
    const at = lines.geometry.attributes.position;
    lines.userData.pairs.forEach(([a, b], i) => {
      at.setXYZ(2 * i, ...points[a]);
      at.setXYZ(2 * i + 1, ...points[b]);
    });
    at.needsUpdate = true;
    if (fresh) this.framePoints(points, palm, side);
    this.dirty = true;
  }

  framePoints(points, palm, side) {
    const v = points.map((p) => new THREE.Vector3(...p));
    const box = new THREE.Box3().setFromPoints(v);
    const centre = box.getCenter(new THREE.Vector3());
    const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, 1e-6);
    const { up, dir } = palmView(...palm.map((i) => v[i]), side);
    this.aim(centre, radius * 1.1, up, dir);
  }

  /** Camera at `centre` + `dir` × the distance that shows a sphere of `radius`, `up` as its up; the distance. */
  aim(centre, radius, up, dir) {
    const distance = radius / Math.sin(THREE.MathUtils.degToRad(this.camera.fov / 2));
    this.camera.position.copy(centre).addScaledVector(dir, distance);
    this.camera.up.copy(up);
    this.camera.near = distance / 100;
    this.camera.far = distance * 100;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(centre);
    this.controls.update();
    return distance;
  }

  render() {
    if (!this.dirty) return;
    this.renderer.render(this.scene, this.camera);
    this.dirty = false;
  }
}
