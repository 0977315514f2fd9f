// Play .glb files with three.js (GLTFLoader + AnimationMixer) in Node and record, at the requested
// times, the local pose and world position of every joint of the first skin.
//
// Usage: node three_sample.mjs JOBS.json
//   JOBS.json: [{"file": "a.glb", "times": [seconds, ...], "out": "a.json"}, ...]  (one Node process for all)
//   each out:  {"joints": [node index per skin joint], "names": [...], "duration": seconds,
//               "rotations": [time][joint][x, y, z, w], "translations": [time][joint][x, y, z],
//               "world": [time][joint][x, y, z]}
//   with "skinned": true in a job, also "skinned": [time][vertex][x, y, z], the first skinned mesh's
//   vertices in world space as three.js skins them (SkinnedMesh.getVertexPosition)
import { readFile, writeFile } from "node:fs/promises";
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
// EXT_meshopt_compression files (the writer's meshopt=true) need the decoder three.js ships.
import { MeshoptDecoder } from "three/examples/jsm/libs/meshopt_decoder.module.js";

// three's FileLoader (used for data: URIs in .gltf files) reports progress with the browser-only
// ProgressEvent; Node lacks it.
globalThis.ProgressEvent ??= class ProgressEvent extends Event {
  constructor(type, init = {}) {
    super(type);
    Object.assign(this, init);
  }
};

async function sample(file, times, skinned) {
  const bytes = await readFile(file);
  const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  const gltf = await new Promise((resolve, reject) => new GLTFLoader().setMeshoptDecoder(MeshoptDecoder).parse(buffer, "", resolve, reject));
  const jointNodes = gltf.parser.json.skins[0].joints;
  const objects = await Promise.all(jointNodes.map((n) => gltf.parser.getDependency("node", n)));

  const mixer = new THREE.AnimationMixer(gltf.scene);
  const clip = gltf.animations[0];
  const action = mixer.clipAction(clip);
  // Play once and hold the last pose, so sampling at the very end does not wrap to the start.
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();

  const rotations = [];
  const translations = [];
  const world = [];
  const vertices = [];
  const p = new THREE.Vector3();
  let mesh = null;
  gltf.scene.traverse((o) => { if (!mesh && o.isSkinnedMesh) mesh = o; });
  for (const t of times) {
    mixer.setTime(t);
    gltf.scene.updateMatrixWorld(true);
    rotations.push(objects.map((o) => [o.quaternion.x, o.quaternion.y, o.quaternion.z, o.quaternion.w]));
    translations.push(objects.map((o) => [o.position.x, o.position.y, o.position.z]));
    world.push(objects.map((o) => p.setFromMatrixPosition(o.matrixWorld).toArray()));
    if (skinned && mesh) {
      mesh.skeleton.update();
      const n = mesh.geometry.attributes.position.count;
      const row = [];
      for (let i = 0; i < n; i++) {
        mesh.getVertexPosition(i, p); // a SkinnedMesh's applies the bone transform
        row.push(p.applyMatrix4(mesh.matrixWorld).toArray());
      }
      vertices.push(row);
    }
  }
  const out = { joints: jointNodes, names: objects.map((o) => o.name), duration: clip.duration, rotations, translations, world };
  if (skinned) out.skinned = vertices;
  return out;
}

const jobs = JSON.parse(await readFile(process.argv[2], "utf8"));
for (const job of jobs) {
  await writeFile(job.out, JSON.stringify(await sample(job.file, job.times, job.skinned === true)));
}
