// Independent sampler for benchmarks/bench_rate_distortion.py: play .glb files with three.js
// (GLTFLoader + MeshoptDecoder + AnimationMixer) in Node and record the world position of named
// joints at every original frame. Same headless approach as three_sample.mjs.
//
// Usage: node rd_sample.mjs JOBS.json
//   JOBS.json: [{"file": "x.glb", "names": [joint name, ...], "fps": 120, "frames": F,
//                "reference": "every.glb", "out": "x.f32"}, ...]   (one Node process for the batch)
//   each out:  raw little-endian float32, [frame][joint][x, y, z] world positions in metres,
//              sampled with mixer.setTime(frame / fps).
//   stdout:    one JSON line per job: {"file", "missing": {name: ancestor used}, "seconds"}
//
// Joints are looked up by glTF node name (parser.json), not three's sanitised names. A joint the
// file does not have (e.g. one a packer folded away) is placed by its nearest ancestor present in
// the file times the static local transforms of the chain between them, taken from the reference
// file's nodes (our every-frame .glb).
import { readFile, writeFile } from "node:fs/promises";
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
import { MeshoptDecoder } from "meshoptimizer";

// three's FileLoader reports progress with the browser-only ProgressEvent; Node lacks it.
globalThis.ProgressEvent ??= class ProgressEvent extends Event {
  constructor(type, init = {}) {
    super(type);
    Object.assign(this, init);
  }
};

async function load(file) {
  const bytes = await readFile(file);
  const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  await MeshoptDecoder.ready;
  const loader = new GLTFLoader().setMeshoptDecoder(MeshoptDecoder);
  return new Promise((resolve, reject) => loader.parse(buffer, "", resolve, reject));
}

/** Local matrix of a glTF JSON node (matrix or TRS). */
function localMatrix(node) {
  const m = new THREE.Matrix4();
  if (node.matrix) return m.fromArray(node.matrix);
  const t = new THREE.Vector3().fromArray(node.translation ?? [0, 0, 0]);
  const r = new THREE.Quaternion().fromArray(node.rotation ?? [0, 0, 0, 1]);
  const s = new THREE.Vector3().fromArray(node.scale ?? [1, 1, 1]);
  return m.compose(t, r, s);
}

async function referenceNodes(file) {
  const bytes = await readFile(file);
  const jsonLength = bytes.readUInt32LE(12);
  const nodes = JSON.parse(bytes.subarray(20, 20 + jsonLength).toString("utf8")).nodes;
  const parent = new Array(nodes.length).fill(-1);
  nodes.forEach((n, i) => (n.children ?? []).forEach((c) => (parent[c] = i)));
  return { nodes, parent, byName: new Map(nodes.map((n, i) => [n.name, i])) };
}

async function sample(job, refCache) {
  const start = performance.now();
  const gltf = await load(job.file);
  const json = gltf.parser.json;
  const index = new Map(json.nodes.map((n, i) => [n.name, i]));
  const objects = [];
  const chains = []; // per joint: [ancestor object, static matrix from ancestor to joint] or null
  const missing = {};
  for (const name of job.names) {
    if (index.has(name)) {
      objects.push(await gltf.parser.getDependency("node", index.get(name)));
      chains.push(null);
      continue;
    }
    if (!refCache.has(job.reference)) refCache.set(job.reference, await referenceNodes(job.reference));
    const ref = refCache.get(job.reference);
    let i = ref.byName.get(name);
    if (i === undefined) throw new Error(`${job.file}: joint ${name} is in neither the file nor the reference`);
    const m = new THREE.Matrix4();
    while (i >= 0 && !index.has(ref.nodes[i].name)) {
      m.premultiply(localMatrix(ref.nodes[i]));
      i = ref.parent[i];
    }
    if (i < 0) throw new Error(`${job.file}: joint ${name} has no ancestor in the file`);
    missing[name] = ref.nodes[i].name;
    objects.push(await gltf.parser.getDependency("node", index.get(ref.nodes[i].name)));
    chains.push(m);
  }

  const mixer = new THREE.AnimationMixer(gltf.scene);
  const action = mixer.clipAction(gltf.animations[0]);
  // Play once and hold the last pose, so sampling at the very end does not wrap to the start.
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();

  const J = job.names.length;
  const out = new Float32Array(job.frames * J * 3);
  const p = new THREE.Vector3();
  const w = new THREE.Matrix4();
  for (let f = 0; f < job.frames; f++) {
    mixer.setTime(f / job.fps);
    gltf.scene.updateMatrixWorld(true);
    for (let j = 0; j < J; j++) {
      const o = objects[j];
      if (chains[j] === null) p.setFromMatrixPosition(o.matrixWorld);
      else p.setFromMatrixPosition(w.multiplyMatrices(o.matrixWorld, chains[j]));
      out.set([p.x, p.y, p.z], (f * J + j) * 3);
    }
  }
  await writeFile(job.out, Buffer.from(out.buffer));
  return { file: job.file, missing, seconds: (performance.now() - start) / 1000 };
}

const jobs = JSON.parse(await readFile(process.argv[2], "utf8"));
const refCache = new Map();
for (const job of jobs) {
  process.stdout.write(JSON.stringify(await sample(job, refCache)) + "\n");
}
