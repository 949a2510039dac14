// Setup shared by the browser tests (not a test file itself).
'use strict';

const path = require('node:path');

const REPO = path.resolve(__dirname, '..', '..');

/** The dashboard as web/build.js builds it (what the service and `cmake --install` serve). */
let builtWeb = null;
function webRoot() {
  if (!builtWeb) {
    builtWeb = path.join(process.env.VN_BUILD_DIR, 'browser-web');
    require(path.join(REPO, 'web', 'build.js')).build(builtWeb);
  }
  return builtWeb;
}

module.exports = { webRoot };
