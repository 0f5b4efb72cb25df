#!/usr/bin/env node
'use strict';
/*
  A long-lived OpenAPS oref0 worker: one JSON request per line on stdin, one JSON reply per
  line on stdout, in order. It calls oref0's own library code (node_modules/oref0, version
  pinned by package-lock.json) exactly as oref0's command-line tools do, so that a decision
  of the worker equals the chain

    oref0-get-profile      -> profile.json          (op "profile")
    oref0-calculate-iob    -> iob.json              (op "determine", step 1)
    oref0-meal             -> meal.json             (op "determine", step 2)
    oref0-determine-basal  -> suggested.json        (op "determine", step 3)

  run on the same JSON files (tests/test_oref.py checks it against those CLIs).

  Requests:
    {"id": n, "op": "profile", "settings": {...}, "bg_targets": {...}, "isf": {...},
     "basal_profile": [...], "preferences": {...}, "carb_ratios": {...}}
    {"id": n, "op": "determine", "profile": {...}, "pumphistory": [...], "clock": "ISO",
     "glucose": [...], "carbhistory": [...], "currenttemp": {...}, "autosens": {...}|null,
     "microbolus": bool}
    {"id": n, "op": "ping"}
  Replies: {"id": n, "ok": true, ...} or {"id": n, "ok": false, "error": "..."}.

  oref0 logs its reasoning with console.error / process.stderr.write: that goes to stderr,
  which the client discards or keeps as a log; stdout carries the replies only (console.log
  is redirected to stderr so nothing else can reach it).
*/

var readline = require('readline');
var getLastGlucose = require('oref0/lib/glucose-get-last');
var determine_basal = require('oref0/lib/determine-basal/determine-basal');
var tempBasalFunctions = require('oref0/lib/basal-set-temp');
var generateIob = require('oref0/lib/iob');
var generateMeal = require('oref0/lib/meal');
var generateProfile = require('oref0/lib/profile/');

var out = process.stdout.write.bind(process.stdout);
console.log = function () { console.error.apply(console, arguments); };

// Every input is handed to oref0 as a fresh copy, as each CLI reads its own file (oref0's
// functions mutate their inputs, e.g. getLastGlucose rewrites obj.glucose).
function copy(x) { return JSON.parse(JSON.stringify(x)); }

// oref0-get-profile's assembly of its inputs (bin/oref0-get-profile.js), without files.
function profile(req) {
    var preferences = copy(req.preferences || {});
    var inputs = {};
    for (var pref in preferences) {
        if (preferences.hasOwnProperty(pref)) { inputs[pref] = preferences[pref]; }
    }
    inputs.max_iob = inputs.max_iob || 0;
    inputs.settings = copy(req.settings);
    inputs.targets = copy(req.bg_targets);
    inputs.basals = copy(req.basal_profile);
    inputs.isf = copy(req.isf);
    inputs.carbratio = copy(req.carb_ratios);
    inputs.temptargets = {};
    inputs.model = {};
    inputs.autotune = {};
    var final_result = { stdout: '', err: '', return_val: 0 };
    var p = generateProfile(final_result, inputs);
    if (p === -1 || typeof p !== 'object') {
        throw new Error('oref0 profile rejected the settings: ' + final_result.err);
    }
    return { profile: p };
}

function determine(req) {
    // oref0-calculate-iob: history, (no 24-h history), profile, clock, autosens.
    var iobInputs = { history: copy(req.pumphistory), history24: null,
                      profile: copy(req.profile), clock: copy(req.clock) };
    if (req.autosens) { iobInputs.autosens = copy(req.autosens); }
    var iob = JSON.parse(JSON.stringify(generateIob(iobInputs)));
    // oref0-meal: pumphistory, profile, clock, glucose, basal profile, carb history.
    var glucose = copy(req.glucose);
    var profile = copy(req.profile);
    var meal = generateMeal({ history: copy(req.pumphistory), profile: profile,
                              basalprofile: copy(req.profile.basalprofile),
                              clock: copy(req.clock), carbs: copy(req.carbhistory || []),
                              glucose: glucose });
    if (glucose.length < 36) {
        meal.mealCOB = 0;
        meal.reason = 'not enough glucose data to calculate carb absorption';
    }
    meal = JSON.parse(JSON.stringify(meal));
    // oref0-determine-basal iob.json currenttemp.json glucose.json profile.json
    //   --meal meal.json [--auto-sens autosens.json] [--microbolus] --currentTime clock
    var glucoseStatus = getLastGlucose(copy(req.glucose));
    var currentTime = new Date(req.clock);
    var rT = determine_basal(glucoseStatus, copy(req.currenttemp), copy(iob), copy(req.profile),
                             req.autosens ? copy(req.autosens) : null, copy(meal),
                             tempBasalFunctions, !!req.microbolus, null, currentTime);
    if (typeof rT.error !== 'undefined') {
        throw new Error('oref0 determine-basal: ' + rT.error);
    }
    return { suggested: JSON.parse(JSON.stringify(rT)), iob: iob[0], meal: meal,
             glucose_status: glucoseStatus };
}

var ops = { profile: profile, determine: determine,
            ping: function () { return { pong: true, node: process.version }; } };

var rl = readline.createInterface({ input: process.stdin, terminal: false });
rl.on('line', function (line) {
    if (!line.trim()) { return; }
    var req, reply;
    try {
        req = JSON.parse(line);
    } catch (e) {
        out(JSON.stringify({ id: null, ok: false, error: 'bad JSON request: ' + e.message }) + '\n');
        return;
    }
    try {
        var fn = ops[req.op];
        if (!fn) { throw new Error('unknown op ' + JSON.stringify(req.op)); }
        reply = fn(req);
        reply.id = req.id;
        reply.ok = true;
    } catch (e) {
        reply = { id: req.id, ok: false, error: String(e && e.message ? e.message : e) };
    }
    out(JSON.stringify(reply) + '\n');
});
rl.on('close', function () { process.exit(0); });
