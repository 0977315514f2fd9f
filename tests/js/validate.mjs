// Validate glTF files with the Khronos glTF-Validator, many files in one Node process.
//
// Usage: node validate.mjs FILE.glb FILE.gltf ...
// Prints one JSON line per file: {"file", "errors", "warnings", "infos", "hints", "messages"}
// (messages: every issue with its code, severity, message and pointer). Exit code 0 unless
// a file could not be read at all; the caller judges the counts.
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

async function validateOne(file) {
  const bytes = new Uint8Array(await readFile(file));
  const dir = path.dirname(file);
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 0,
    // External resources (a .gltf's side .bin) are resolved next to the file.
    externalResourceFunction: async (uri) => new Uint8Array(await readFile(path.join(dir, decodeURIComponent(uri)))),
  });
  const issues = report.issues;
  return {
    file,
    errors: issues.numErrors,
    warnings: issues.numWarnings,
    infos: issues.numInfos,
    hints: issues.numHints,
    messages: issues.messages.map((m) => ({ code: m.code, severity: m.severity, message: m.message, pointer: m.pointer })),
  };
}

for (const file of process.argv.slice(2)) {
  process.stdout.write(JSON.stringify(await validateOne(file)) + "\n");
}
