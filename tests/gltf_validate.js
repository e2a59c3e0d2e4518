#!/usr/bin/env node
// Validates .glb/.gltf files with the Khronos glTF-Validator (npm package gltf-validator) and exits non-zero
// when any file has an error (or, with --same-as, lost meshes, skins, materials, textures or images).
//
//   NODE_PATH=build-ci/npm/node_modules node tests/gltf_validate.js OUT.glb [--same-as IN.glb] [--max-warnings N]
//
// Prints one line per file (errors, warnings, infos, hints) and every error and warning message.
// --same-as IN.glb: OUT must have as many meshes, skins, materials, textures and images as IN.
// --max-warnings N: more than N warnings is a failure too (default: warnings are reported only).
'use strict';
const fs = require('fs');
const path = require('path');

let validator;
try {
  validator = require('gltf-validator');
} catch (e) {
  console.error('gltf_validate: cannot load the gltf-validator package (set NODE_PATH to its node_modules): ' + e);
  process.exit(2);
}

const files = [];
let sameAs = null;
let maxWarnings = -1;
const args = process.argv.slice(2);
for (let i = 0; i < args.length; ++i) {
  if (args[i] === '--same-as') sameAs = args[++i];
  else if (args[i] === '--max-warnings') maxWarnings = parseInt(args[++i], 10);
  else files.push(args[i]);
}
if (files.length === 0 || (sameAs !== null && sameAs === undefined)) {
  console.error('usage: gltf_validate.js FILE.glb... [--same-as INPUT.glb] [--max-warnings N]');
  process.exit(2);
}

// The glTF JSON of a .glb (first chunk) or a .gltf file.
function gltfJson(bytes) {
  if (bytes.length >= 20 && bytes.readUInt32LE(0) === 0x46546c67) {
    const len = bytes.readUInt32LE(12);
    if (bytes.readUInt32LE(16) !== 0x4e4f534a || 20 + len > bytes.length) throw new Error('GLB without a JSON chunk');
    return JSON.parse(bytes.subarray(20, 20 + len).toString('utf8'));
  }
  return JSON.parse(bytes.toString('utf8'));
}

const kCounted = ['meshes', 'skins', 'materials', 'textures', 'images'];
function counts(json) {
  const c = {};
  for (const k of kCounted) c[k] = (json[k] || []).length;
  return c;
}

async function validateOne(file, reference) {
  const bytes = fs.readFileSync(file);
  const report = await validator.validateBytes(new Uint8Array(bytes), {
    uri: path.basename(file),
    maxIssues: 0,  // no limit
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        fs.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)), (err, data) => {
          if (err) reject(err.toString());
          else resolve(new Uint8Array(data));
        });
      }),
  });
  const is = report.issues;
  let ok = is.numErrors === 0 && (maxWarnings < 0 || is.numWarnings <= maxWarnings);
  console.log(`${file}: ${is.numErrors} errors, ${is.numWarnings} warnings, ${is.numInfos} infos, ${is.numHints} hints`);
  const warnings = new Map();  // code -> [count, first message]: repeated warnings are one line
  for (const m of is.messages) {
    if (m.severity === 0) {  // 0 error, 1 warning, 2 info, 3 hint
      console.log(`  error ${m.code} at ${m.pointer || '-'}: ${m.message}`);
    } else if (m.severity === 1) {
      const w = warnings.get(m.code);
      if (w) ++w[0];
      else warnings.set(m.code, [1, m]);
    }
  }
  for (const [code, [count, m]] of warnings)
    console.log(`  warning ${code}${count > 1 ? ` (x${count}, first)` : ''} at ${m.pointer || '-'}: ${m.message}`);
  if (reference) {
    const got = counts(gltfJson(bytes));
    for (const k of kCounted) {
      if (got[k] !== reference[k]) {
        console.log(`  error: ${got[k]} ${k}, the input has ${reference[k]}`);
        ok = false;
      }
    }
  }
  return ok;
}

(async () => {
  let failed = 0;
  const reference = sameAs ? counts(gltfJson(fs.readFileSync(sameAs))) : null;
  for (const f of files) {
    try {
      if (!(await validateOne(f, reference))) ++failed;
    } catch (e) {
      console.log(`${f}: the validator could not read it: ${e}`);
      ++failed;
    }
  }
  process.exit(failed === 0 ? 0 : 1);
})();
