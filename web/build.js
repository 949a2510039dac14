#!/usr/bin/env node
// Builds the dashboard into a folder the service serves (--web-root) and `cmake --install`
// installs: copies index.html, app.js and style.css, stripping comments and blank space.
// Plain Node, no packages: `npm ci && npm run build` works offline, and so does CMake calling
// `node web/build.js --out <dir>` directly.
//
//   node build.js [--out DIR]   (default: web/dist)
'use strict';

const fs = require('node:fs');
const path = require('node:path');

const SRC = __dirname;
const FILES = ['index.html', 'app.js', 'style.css'];

// Drops whole-line // comments and trailing blanks; code is kept verbatim, so a string that
// happens to contain "//" is never touched (only lines that start with it are comments).
function minifyJs(src) {
  return src.split('\n')
    .filter((line) => !/^\s*\/\//.test(line))
    .map((line) => line.replace(/\s+$/, ''))
    .filter((line) => line !== '')
    .join('\n') + '\n';
}

function minifyCss(src) {
  return src.replace(/\/\*[\s\S]*?\*\//g, '').replace(/\s*\n\s*/g, '').replace(/\s*([{};,])\s*/g, '$1').trim() + '\n';
}

// Whitespace between tags becomes one space (what HTML renders anyway); text and attribute
// values stay as written.
function minifyHtml(src) {
  return src.replace(/<!--[\s\S]*?-->/g, '').replace(/>\s+</g, '> <').trim() + '\n';
}

function build(out) {
  fs.mkdirSync(out, { recursive: true });
  const report = [];
  for (const name of FILES) {
    const src = fs.readFileSync(path.join(SRC, name), 'utf8');
    const ext = path.extname(name);
    const min = ext === '.js' ? minifyJs(src) : ext === '.css' ? minifyCss(src) : minifyHtml(src);
    // Write to a temporary name then rename: a service serving `out` never reads half a file.
    const tmp = path.join(out, `.${name}.tmp`);
    fs.writeFileSync(tmp, min);
    fs.renameSync(tmp, path.join(out, name));
    report.push(`${name} ${src.length} -> ${min.length} bytes`);
  }
  return report;
}

if (require.main === module) {
  const args = process.argv.slice(2);
  const i = args.indexOf('--out');
  const out = path.resolve(i >= 0 && args[i + 1] ? args[i + 1] : path.join(SRC, 'dist'));
  try {
    for (const line of build(out)) console.log(line);
    console.log(`dashboard built into ${out}`);
  } catch (e) {
    console.error(`web build failed: ${e.message}`);
    process.exit(1);
  }
}

module.exports = { build, minifyJs, minifyCss, minifyHtml };
