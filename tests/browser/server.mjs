// What the browser scripts share: `hopper serve` on a free loopback port over a database
// in `dir`, and its shutdown with the browser.
import { spawn } from "node:child_process";
import { existsSync, rmSync } from "node:fs";
import { join, resolve, dirname } from "node:path";
import { fileURLToPath } from "node:url";
import { createInterface } from "node:readline";

export const ROOT = resolve(dirname(fileURLToPath(import.meta.url)), "../..");
export const HOPPER = process.env.HOPPER_BIN || join(ROOT, "target/release/hopper");
export const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";

/** Starts `hopper serve` with `args` after the bind and database; `url` resolves once it
 * prints the address it listens on. */
export function startServer(dir, args) {
  if (!existsSync(HOPPER)) throw new Error(`no hopper binary at ${HOPPER} (cargo build --release -p hopper-cli)`);
  const child = spawn(HOPPER, ["serve", "--bind", "127.0.0.1:0", "--db", join(dir, "hopper.db"), ...args],
    { stdio: ["ignore", "pipe", "pipe"] });
  let stderr = "";
  child.stderr.on("data", (d) => { stderr = (stderr + d).slice(-4000); });
  const url = new Promise((ok, ko) => {
    createInterface({ input: child.stdout }).on("line", (l) => {
      const m = l.match(/listening on (http:\/\/\S+)/);
      if (m) ok(m[1]);
    });
    child.on("exit", (code) => ko(new Error(`hopper serve exited (${code}): ${stderr}`)));
    setTimeout(() => ko(new Error(`hopper serve did not start in 30 s: ${stderr}`)), 30000);
  });
  return { child, url };
}

/** Closes the browser (if it started), stops the server and removes `dir`. */
export async function shutDown(browser, server, dir) {
  if (browser) await browser.close();
  server.child.kill("SIGTERM");
  await new Promise((ok) => { server.child.once("exit", ok); setTimeout(ok, 5000); });
  rmSync(dir, { recursive: true, force: true });
}
