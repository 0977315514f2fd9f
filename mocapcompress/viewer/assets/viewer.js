// The mocapcompress viewer: the compressed clip played by three.js (GLTFLoader + AnimationMixer on the
// glTF writer's exact .glb bytes) against the original's dense world joint positions (metres, Y-up).
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const $ = (id) => document.getElementById(id);
const DATA = JSON.parse($("mc-data").textContent);
const TOLERANCE = 1e-4; // self-check: three.js pose vs KeyframedClip.sample(), fraction of body height

const ORIGINAL_COLOUR = new THREE.Color(0xb8c0cc);

// Error colour: green (none) through yellow to red (the clip's largest error).
function errorColour(fraction, out) {
  const f = Math.min(Math.max(fraction, 0), 1);
  return out.setHSL((1 - f) * 0.33, 0.9, 0.5);
}

async function decodeClip(c) {
  const [orig, keyPos, err] = await Promise.all([
    window.mcInflate(c.original), window.mcInflate(c.keyPositions), window.mcInflate(c.error),
  ]);
  const F = c.frames, J = c.joints;
  const error = new Float32Array(F * J);
  const e16 = new Uint16Array(err);
  for (let i = 0; i < e16.length; i++) error[i] = e16[i] * c.errorStep;
  const frameError = new Float32Array(F);
  let worst = 0;
  for (let f = 0; f < F; f++) {
    let m = 0;
    for (let j = 0; j < J; j++) m = Math.max(m, error[f * J + j]);
    frameError[f] = m;
    if (m > frameError[worst]) worst = f;
  }
  return { ...c, original: new Float32Array(orig), keyPositions: new Float32Array(keyPos), error, frameError, worst };
}

// The glb through GLTFLoader; joints are nodes 0..J-1 (the writer's layout), found by node index.
async function loadPlayer(c) {
  const glb = window.mcBytes(c.glb);
  const gltf = await new GLTFLoader().parseAsync(glb.buffer, "");
  const bones = new Array(c.joints);
  for (const [object, refs] of gltf.parser.associations) {
    if (refs && refs.nodes !== undefined && refs.nodes < c.joints && object.isObject3D) bones[refs.nodes] = object;
  }
  if (bones.some((b) => !b)) throw new Error("the glb lacks a node for some joint");
  const mixer = new THREE.AnimationMixer(gltf.scene);
  const action = mixer.clipAction(gltf.animations[0]);
  // LoopOnce + clamp: a time at the clip's end is its last key, not the first one again.
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
  const pose = (seconds) => {
    action.paused = false; // a clamped action pauses itself at the end; setTime must still move it
    action.enabled = true;
    mixer.setTime(seconds);
    gltf.scene.updateMatrixWorld(true);
  };
  return { gltf, bones, mixer, action, pose };
}

// World joint positions of the three.js pose, relative to the glTF scene's parent (our offset group).
function playerPositions(player, out) {
  const inv = new THREE.Matrix4().copy(player.gltf.scene.parent ? player.gltf.scene.parent.matrixWorld : new THREE.Matrix4()).invert();
  const v = new THREE.Vector3();
  player.bones.forEach((b, j) => {
    v.setFromMatrixPosition(b.matrixWorld).applyMatrix4(inv);
    out[3 * j] = v.x; out[3 * j + 1] = v.y; out[3 * j + 2] = v.z;
  });
  return out;
}

function selfCheck(clip, player) {
  const J = clip.joints, pos = new Float64Array(3 * J);
  let maxDiff = 0, worstKey = -1, worstJoint = -1;
  clip.keys.forEach((key, k) => {
    player.pose(Math.fround(key / clip.fps)); // the writer's float32 key time
    playerPositions(player, pos);
    for (let j = 0; j < J; j++) {
      const o = 3 * (k * J + j);
      const d = Math.hypot(pos[3 * j] - clip.keyPositions[o], pos[3 * j + 1] - clip.keyPositions[o + 1],
        pos[3 * j + 2] - clip.keyPositions[o + 2]);
      if (!(d <= maxDiff)) { maxDiff = d; worstKey = key; worstJoint = j; } // NaN counts as the worst
    }
  });
  return {
    name: clip.name, frames: clip.frames, joints: J, keys: clip.keys.length,
    max_difference: maxDiff, worst_key: worstKey, worst_joint: clip.names[worstJoint], body_height: clip.bodyHeight,
    relative_difference: maxDiff / clip.bodyHeight, ok: maxDiff <= TOLERANCE * clip.bodyHeight,
  };
}

function bonePairs(parents) {
  const pairs = [];
  parents.forEach((p, j) => { if (p >= 0) pairs.push(p, j); });
  return pairs;
}

function makeSkeletonLines(pairs, colour) {
  const geo = new THREE.BufferGeometry();
  geo.setAttribute("position", new THREE.BufferAttribute(new Float32Array(pairs.length * 3), 3));
  geo.setAttribute("color", new THREE.BufferAttribute(new Float32Array(pairs.length * 3).fill(1), 3));
  const lines = new THREE.LineSegments(geo, new THREE.LineBasicMaterial({ vertexColors: true, color: colour, depthTest: false, transparent: true }));
  lines.renderOrder = 2;
  lines.frustumCulled = false;
  return lines;
}

function makeJointPoints(J, size) {
  const geo = new THREE.BufferGeometry();
  geo.setAttribute("position", new THREE.BufferAttribute(new Float32Array(J * 3), 3));
  geo.setAttribute("color", new THREE.BufferAttribute(new Float32Array(J * 3), 3));
  const points = new THREE.Points(geo, new THREE.PointsMaterial({ size, vertexColors: true, depthTest: false, transparent: true }));
  points.renderOrder = 3;
  points.frustumCulled = false;
  return points;
}

function motionBox(clip) {
  const box = new THREE.Box3(), v = new THREE.Vector3(), J = clip.joints;
  const step = Math.max(1, Math.floor(clip.frames / 400));
  for (let f = 0; f < clip.frames; f += step) {
    for (let j = 0; j < J; j++) box.expandByPoint(v.fromArray(clip.original, 3 * (f * J + j)));
  }
  return box;
}

class Viewer {
  constructor() {
    this.view = $("view");
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x1d1f24);
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.view.append(this.renderer.domElement);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x444455, 2.0));
    const sun = new THREE.DirectionalLight(0xffffff, 1.5);
    sun.position.set(3, 6, 4);
    this.scene.add(sun);
    this.playing = true;
    this.speed = 1;
    this.time = 0; // seconds
    this.clock = new THREE.Clock();
    addEventListener("resize", () => this.resize());
    this.bindUi();
  }

  resize() {
    const w = this.view.clientWidth || 800, h = this.view.clientHeight || 500;
    this.renderer.setSize(w, h, true);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    for (const id of ["timeline", "strip"]) $(id).width = $(id).clientWidth || w;
    this.drawTimeline();
  }

  show(clip, player) {
    if (this.root) this.scene.remove(this.root);
    this.clip = clip;
    this.player = player;
    const J = clip.joints, h = clip.bodyHeight;
    this.root = new THREE.Group();
    this.compressed = new THREE.Group(); // offset sideways in side-by-side mode
    this.compressed.add(player.gltf.scene);
    player.gltf.scene.traverse((o) => {
      if (o.isMesh) {
        o.frustumCulled = false; // skinned: the bind-pose bounds say nothing of where it is now
        o.material = new THREE.MeshStandardMaterial({ color: 0x6f8fbf, roughness: 0.7, transparent: true, opacity: 0.8 });
        this.mesh = o;
      }
    });
    this.pairs = bonePairs(clip.parents);
    this.originalLines = makeSkeletonLines(this.pairs, 0xffffff);
    this.compressedLines = makeSkeletonLines(this.pairs, 0xffffff);
    this.compressedPoints = makeJointPoints(J, Math.max(h * 0.025, 0.01));
    this.compressed.add(this.compressedLines, this.compressedPoints);
    this.root.add(this.originalLines, this.compressed);
    const box = motionBox(clip);
    this.box = box;
    const size = box.getSize(new THREE.Vector3()), centre = box.getCenter(new THREE.Vector3());
    const extent = Math.max(size.x, size.z, h) * 1.4;
    const step = extent > 20 ? 2 : extent > 6 ? 1 : 0.5; // grid lines every 0.5 m, 1 m or 2 m
    const cells = Math.max(2, Math.ceil(extent / step));
    const grid = new THREE.GridHelper(cells * step, cells, 0x59606c, 0x363b44);
    grid.position.set(centre.x, box.min.y, centre.z);
    this.root.add(grid);
    // The compressed figure's own floor, shown when it stands aside.
    this.compressedGrid = grid.clone();
    this.compressedGrid.visible = false;
    this.compressed.add(this.compressedGrid);
    this.scene.add(this.root);
    this.buffer = new Float64Array(3 * J);
    const posesPerKey = new Set(clip.keys);
    this.isKey = (f) => posesPerKey.has(f);
    $("scrub").max = String(clip.frames - 1);
    $("loopA").max = $("loopB").max = String(clip.frames - 1);
    $("loopA").value = "0";
    $("loopB").value = String(clip.frames - 1);
    const cm = (m) => `${(m * 100).toFixed(2)} cm`;
    $("legend").textContent = `original: grey; compressed (glTF, three.js ${DATA.three}): coloured by joint error, ` +
      `green 0 → red ${cm(clip.maxError)} (${((clip.maxError / h) * 100).toFixed(2)}% of body height ${h.toFixed(2)} m)`;
    const i = clip.info || {};
    $("info").textContent = `${clip.name}: ${clip.frames} frames at ${+clip.fps.toFixed(3)} fps, ${clip.keys.length} keys` +
      (i.method ? ` (${i.method})` : "") + `, ${J} joints`;
    this.setSide($("side").checked);
    this.time = Math.min(this.time, (clip.frames - 1) / clip.fps);
    this.resize();
    this.fit();
    this.update();
  }

  setSide(side) {
    // Beside the original across the motion's narrower horizontal side, so a long walk stays apart.
    const size = this.box.getSize(new THREE.Vector3()), h = this.clip.bodyHeight;
    const alongX = size.x <= size.z;
    const offset = side ? Math.max((alongX ? size.x : size.z) + h * 0.3, h * 0.8) : 0;
    this.compressed.position.set(alongX ? offset : 0, 0, alongX ? 0 : offset);
    this.compressedGrid.visible = side;
    this.compressed.updateMatrixWorld(true);
    if (this.box) this.fit();
  }

  fit() {
    const box = this.box.clone();
    if (this.compressed.position.lengthSq()) box.union(this.box.clone().translate(this.compressed.position));
    const centre = box.getCenter(new THREE.Vector3());
    const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, this.clip.bodyHeight * 0.6);
    const fov = THREE.MathUtils.degToRad(this.camera.fov);
    // The bounding sphere of a box overstates it: 0.8 of the sphere's distance still frames the motion.
    const distance = (radius / Math.sin(Math.min(fov, fov * this.camera.aspect) / 2)) * 0.8;
    const dir = new THREE.Vector3(0.55, 0.35, 1).normalize();
    this.camera.position.copy(centre).addScaledVector(dir, distance);
    this.camera.near = distance / 100;
    this.camera.far = distance * 10;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(centre);
    this.controls.update();
  }

  frame() {
    return Math.min(this.clip.frames - 1, Math.max(0, Math.round(this.time * this.clip.fps)));
  }

  loopRange() {
    const last = this.clip.frames - 1;
    const read = (id, fallback) => { const v = parseInt($(id).value, 10); return Number.isFinite(v) ? v : fallback; };
    let a = Math.min(Math.max(read("loopA", 0), 0), last);
    let b = Math.min(Math.max(read("loopB", last), 0), last);
    if (b < a) [a, b] = [b, a];
    return $("loop").checked ? [a, b] : [0, last];
  }

  seek(frame) {
    this.time = Math.min(Math.max(frame, 0), this.clip.frames - 1) / this.clip.fps;
    this.update();
  }

  tick() {
    const dt = this.clock.getDelta();
    if (this.playing && this.clip) {
      const [a, b] = this.loopRange();
      const fps = this.clip.fps;
      this.time += dt * this.speed;
      if (this.time * fps > b + 0.5 || this.time * fps < a - 0.5) this.time = a / fps;
      this.update();
    }
    this.controls.update();
    this.renderer.render(this.scene, this.camera);
  }

  update() {
    const clip = this.clip, J = clip.joints, f = this.frame();
    // The compressed pose: three.js at the continuous time; the original at the nearest frame.
    this.player.pose(this.time);
    playerPositions(this.player, this.buffer);
    const colour = new THREE.Color(), top = clip.maxError > 0 ? clip.maxError : 1;
    const oPos = this.originalLines.geometry.attributes.position, oCol = this.originalLines.geometry.attributes.color;
    const cPos = this.compressedLines.geometry.attributes.position, cCol = this.compressedLines.geometry.attributes.color;
    const pPos = this.compressedPoints.geometry.attributes.position, pCol = this.compressedPoints.geometry.attributes.color;
    this.pairs.forEach((j, v) => {
      const o = 3 * (f * J + j);
      oPos.setXYZ(v, clip.original[o], clip.original[o + 1], clip.original[o + 2]);
      oCol.setXYZ(v, ORIGINAL_COLOUR.r, ORIGINAL_COLOUR.g, ORIGINAL_COLOUR.b);
      cPos.setXYZ(v, this.buffer[3 * j], this.buffer[3 * j + 1], this.buffer[3 * j + 2]);
      errorColour(clip.error[f * J + j] / top, colour);
      cCol.setXYZ(v, colour.r, colour.g, colour.b);
    });
    for (let j = 0; j < J; j++) {
      pPos.setXYZ(j, this.buffer[3 * j], this.buffer[3 * j + 1], this.buffer[3 * j + 2]);
      errorColour(clip.error[f * J + j] / top, colour);
      pCol.setXYZ(j, colour.r, colour.g, colour.b);
    }
    for (const a of [oPos, oCol, cPos, cCol, pPos, pCol]) a.needsUpdate = true;
    this.originalLines.visible = $("orig").checked;
    if (this.mesh) this.mesh.visible = $("mesh").checked;
    $("scrub").value = String(f);
    $("frame").textContent = `frame ${f} / ${clip.frames - 1}  ${(f / clip.fps).toFixed(2)} s  ` +
      `${this.isKey(f) ? "key" : "   "}  max error ${(clip.frameError[f] * 100).toFixed(2)} cm`;
    this.drawTimeline();
  }

  drawTimeline() {
    const clip = this.clip;
    if (!clip) return;
    const tl = $("timeline"), st = $("strip"), F = clip.frames;
    const x = (f, w) => ((f + 0.5) / F) * w;
    let g = tl.getContext("2d");
    g.fillStyle = "#1d1f24";
    g.fillRect(0, 0, tl.width, tl.height);
    const [a, b] = this.loopRange();
    if ($("loop").checked) {
      g.fillStyle = "#3b4a63";
      g.fillRect(x(a, tl.width) - 1, 0, x(b, tl.width) - x(a, tl.width) + 2, tl.height);
    }
    g.fillStyle = "#e8c65a";
    for (const k of clip.keys) g.fillRect(Math.floor(x(k, tl.width)), 3, 1, tl.height - 6);
    g = st.getContext("2d");
    g.drawImage(this.errorStrip(st.width, st.height), 0, 0);
    const f = this.frame();
    for (const [canvas, ctx] of [[tl, tl.getContext("2d")], [st, g]]) {
      ctx.fillStyle = "#ffffff";
      ctx.fillRect(Math.floor(x(f, canvas.width)) - 1, 0, 2, canvas.height);
    }
  }

  // The error strip, drawn once per clip and size (every frame only the playhead moves).
  errorStrip(width, height) {
    const clip = this.clip, F = clip.frames, key = [clip, width, height];
    if (this.stripKey && this.stripKey.every((v, i) => v === key[i])) return this.stripCanvas;
    const canvas = (this.stripCanvas = this.stripCanvas || document.createElement("canvas"));
    canvas.width = width;
    canvas.height = height;
    this.stripKey = key;
    const g = canvas.getContext("2d");
    g.fillStyle = "#1d1f24";
    g.fillRect(0, 0, width, height);
    const top = clip.maxError > 0 ? clip.maxError : 1, colour = new THREE.Color();
    // One bar per pixel column: the largest error of the frames it covers.
    for (let px = 0; px < width; px++) {
      const f0 = Math.floor((px / width) * F), f1 = Math.max(f0 + 1, Math.floor(((px + 1) / width) * F));
      let m = 0;
      for (let f = f0; f < f1 && f < F; f++) m = Math.max(m, clip.frameError[f]);
      errorColour(m / top, colour);
      g.fillStyle = `#${colour.getHexString()}`;
      const hgt = Math.max(1, (m / top) * (height - 2));
      g.fillRect(px, height - hgt, 1, hgt);
    }
    return canvas;
  }

  bindUi() {
    const toggle = () => {
      this.playing = !this.playing;
      $("play").textContent = this.playing ? "Pause" : "Play";
      this.clock.getDelta();
    };
    $("play").onclick = toggle;
    addEventListener("keydown", (e) => { if (e.code === "Space" && e.target.tagName !== "INPUT") { e.preventDefault(); toggle(); } });
    $("speed").onchange = () => { this.speed = parseFloat($("speed").value); };
    $("scrub").oninput = () => this.seek(parseInt($("scrub").value, 10));
    $("worst").onclick = () => { if (this.playing) toggle(); this.seek(this.clip.worst); };
    $("setA").onclick = () => { $("loopA").value = String(this.frame()); $("loop").checked = true; this.drawTimeline(); };
    $("setB").onclick = () => { $("loopB").value = String(this.frame()); $("loop").checked = true; this.drawTimeline(); };
    for (const id of ["loop", "loopA", "loopB"]) $(id).onchange = () => this.drawTimeline();
    $("side").onchange = () => { this.setSide($("side").checked); this.update(); };
    $("mesh").onchange = $("orig").onchange = () => this.update();
    $("fit").onclick = () => this.fit();
    for (const id of ["timeline", "strip"]) {
      const canvas = $(id);
      const seekTo = (e) => {
        const r = canvas.getBoundingClientRect();
        this.seek(Math.floor(((e.clientX - r.left) / r.width) * this.clip.frames));
      };
      canvas.onpointerdown = (e) => { canvas.setPointerCapture(e.pointerId); seekTo(e); };
      canvas.onpointermove = (e) => { if (e.buttons) seekTo(e); };
    }
  }
}

function writeSelfTest(result) {
  $("selftest").textContent = JSON.stringify(result, null, 1);
  document.documentElement.dataset.selftest = result.ok ? "pass" : "fail";
}

export async function main() {
  const result = { ok: false, three: DATA.three, clips: [], console_errors: window.mcErrors };
  try {
    const clips = await Promise.all(DATA.clips.map(decodeClip));
    const players = [];
    for (const clip of clips) {
      const player = await loadPlayer(clip);
      result.clips.push(selfCheck(clip, player));
      players.push(player);
    }
    const first = result.clips[0];
    Object.assign(result, {
      frames: first.frames, joints: first.joints, keys: first.keys,
      max_difference: Math.max(...result.clips.map((c) => c.max_difference)),
      max_relative_difference: Math.max(...result.clips.map((c) => c.relative_difference)),
    });
    const viewer = new Viewer();
    const select = $("clip");
    clips.forEach((c, i) => select.append(new Option(`${c.name} (${c.frames} frames)`, String(i))));
    select.disabled = clips.length < 2;
    select.onchange = () => viewer.show(clips[+select.value], players[+select.value]);
    const hash = new URLSearchParams(location.hash.slice(1));
    viewer.show(clips[0], players[0]);
    if (hash.has("frame")) {
      viewer.playing = false;
      $("play").textContent = "Play";
      viewer.seek(hash.get("frame") === "worst" ? clips[0].worst : parseInt(hash.get("frame"), 10) || 0);
    }
    if (hash.has("side")) { $("side").checked = true; viewer.setSide(true); viewer.update(); }
    viewer.renderer.render(viewer.scene, viewer.camera);
    viewer.renderer.setAnimationLoop(() => viewer.tick());
  } catch (e) {
    window.mcErrors.push(`viewer: ${(e && e.stack) || e}`);
  }
  const finish = () => {
    result.ok = result.clips.length === DATA.clips.length && result.clips.every((c) => c.ok) && window.mcErrors.length === 0;
    writeSelfTest(result);
  };
  finish();
  // Again after some frames were drawn, so an error of the render loop shows in the self-check too.
  setTimeout(finish, 1000);
}
