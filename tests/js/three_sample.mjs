// Play a .glb with three.js (GLTFLoader + AnimationMixer) in Node and print the local pose of
// every skin joint at the requested times.
//
// Usage: node three_sample.mjs FILE.glb TIMES.json OUT.json
//   TIMES.json: a JSON array of times in seconds.
//   OUT.json:   {"joints": [node index per skin joint], "names": [...],
//                "rotations": [[x, y, z, w] per joint] per time, "translations": [[x, y, z] per joint] per time,
//                "duration": seconds}
import { readFile, writeFile } from "node:fs/promises";
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";

const [file, timesFile, outFile] = process.argv.slice(2);
const bytes = await readFile(file);
const times = JSON.parse(await readFile(timesFile, "utf8"));
const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);

const gltf = await new Promise((resolve, reject) => new GLTFLoader().parse(buffer, "", resolve, reject));
const skinIndex = 0;
const jointNodes = gltf.parser.json.skins[skinIndex].joints;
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
for (const t of times) {
  mixer.setTime(t);
  rotations.push(objects.map((o) => [o.quaternion.x, o.quaternion.y, o.quaternion.z, o.quaternion.w]));
  translations.push(objects.map((o) => [o.position.x, o.position.y, o.position.z]));
}
await writeFile(
  outFile,
  JSON.stringify({ joints: jointNodes, names: objects.map((o) => o.name), rotations, translations, duration: clip.duration }),
);
