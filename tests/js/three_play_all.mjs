// Play every animation of glTF files with three.js (GLTFLoader + AnimationMixer) in Node and record,
// at the requested times, the world position of every joint of the first skin.
//
// Usage: node three_play_all.mjs JOBS.json
//   JOBS.json: [{"file": "a.glb", "times": [[seconds, ...] per animation], "out": "a.json"}, ...]
//   each out:  {"names": [...], "animations": [{"name", "duration", "world": [time][joint][x, y, z]}]}
// Each animation is played on a freshly parsed scene, so no pose carries over from the one before.
// A .gltf's external files (buffers, images) are resolved next to it.
import { readFile, writeFile } from "node:fs/promises";
import path from "node:path";
import { pathToFileURL } from "node:url";
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
import { MeshoptDecoder } from "three/examples/jsm/libs/meshopt_decoder.module.js";

globalThis.ProgressEvent ??= class ProgressEvent extends Event {
  constructor(type, init = {}) {
    super(type);
    Object.assign(this, init);
  }
};
globalThis.self ??= globalThis; // the loader reads self.URL for images stored in buffer views
// Node has no image decoding: textures are not needed to play animations, so images load as empty.
THREE.ImageLoader.prototype.load = function (url, onLoad) {
  const image = { width: 1, height: 1, data: new Uint8Array(4) };
  if (onLoad) setTimeout(() => onLoad(image), 0);
  return image;
};
THREE.ImageBitmapLoader.prototype.load = THREE.ImageLoader.prototype.load;
// Resolve file: URLs (external .bin files) from disk.
const fetchBefore = globalThis.fetch;
globalThis.fetch = async (url, init) => {
  const href = typeof url === "string" ? url : url.url;
  if (href.startsWith("file:")) {
    const bytes = await readFile(new URL(href));
    return new Response(bytes);
  }
  return fetchBefore(url, init);
};

async function parse(file) {
  const bytes = await readFile(file);
  const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  const base = pathToFileURL(path.dirname(path.resolve(file)) + path.sep).href;
  return new Promise((resolve, reject) =>
    new GLTFLoader().setMeshoptDecoder(MeshoptDecoder).parse(buffer, base, resolve, reject));
}

async function play(file, timesPerAnimation) {
  const first = await parse(file);
  const out = { names: [], animations: [] };
  for (let a = 0; a < first.animations.length; a++) {
    const gltf = a === 0 ? first : await parse(file);
    const jointNodes = gltf.parser.json.skins[0].joints;
    const objects = await Promise.all(jointNodes.map((n) => gltf.parser.getDependency("node", n)));
    out.names = objects.map((o) => o.name);
    const mixer = new THREE.AnimationMixer(gltf.scene);
    const clip = gltf.animations[a];
    const action = mixer.clipAction(clip);
    action.setLoop(THREE.LoopOnce, 1);
    action.clampWhenFinished = true;
    action.play();
    const world = [];
    const p = new THREE.Vector3();
    for (const t of timesPerAnimation[a] ?? []) {
      mixer.setTime(t);
      gltf.scene.updateMatrixWorld(true);
      world.push(objects.map((o) => p.setFromMatrixPosition(o.matrixWorld).toArray()));
    }
    out.animations.push({ name: clip.name, duration: clip.duration, world });
  }
  return out;
}

const jobs = JSON.parse(await readFile(process.argv[2], "utf8"));
for (const job of jobs) {
  await writeFile(job.out, JSON.stringify(await play(job.file, job.times)));
}
